"""Compile every numba kernel once and write the cache: ``python -m showctl.preflight.warm``.

(Here, in preflight, because preflight is what runs every kernel: ``simulate`` in its closed
loop, the barrier filter, the static checks and the monitor; ``showctl.kernel`` itself imports
none of them.)

The kernels use ``cache=True``: the first process that needs one compiles it (about 35 s of
CPU for all of them on this project's machine, see ``docs/performance.md``) and writes the
cache beside the sources; later processes load it. A machine whose cache starts empty (CI)
pays that in whichever test first needs a kernel, and several test processes started together
(pytest-xdist) may each compile the same kernels at once. Running this module once before
them pays it once, in one process.

It runs, on small shows built here (no file needed): ``simulate`` with APF (the fused ticks,
the pair lists, the reference, the metrics, the last frame), ``simulate`` with the barrier
filter (the law tick by tick, the filter's kernel), preflight's static checks (the block
sampler, the bounds, the Verlet lists) and the closed-loop monitor's separation. Prints the
CPU seconds of each as JSON.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

import numpy as np


def _grid_raw(side: int, method: str) -> dict[str, Any]:
    """A ``side^2``-drone grid (5 m) at 10 m that swaps corners, with a vertical wave."""
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="xy"), -1)
    xy = g.reshape(-1, 2) * 5.0 - 2.5 * (side - 1)
    start = np.c_[xy, np.zeros(len(xy))]
    return {
        "version": 1, "name": f"warm-up {method}", "drones": len(xy),
        "initial": start.tolist(), "graph": {"kind": "knn", "k": 4},
        "controller": {"gains": "auto",
                       "avoidance": {"enabled": True, "b": 10, "rho_min": 1.0, "d": 3.0,
                                     "delta": 1.0, "method": method},
                       "anchoring": {"enabled": True, "k_p": 1.0, "pinned": "all"}},
        "limits": {"max_speed_m_s": 8, "max_accel_m_s2": 4},
        "formations": [{"t": 0, "hold_s": 1, "offsets": start.tolist()},
                       {"t": 6, "offsets": start[::-1].tolist()}],
        "motions": [{"kind": "sinusoid", "amplitude_m": [0, 0, 0.5], "period_s": 4,
                     "phase_deg": 0, "t_start_s": 1, "t_end_s": 7, "ramp_s": 1}],
        "duration_s": 8, "altitude_m": 10, "safety": {"min_distance_m": 1.0},
    }


def warm() -> dict[str, float]:
    """Compile (or load) every kernel; the process CPU seconds of each step."""
    from showctl.kernel import KERNEL_ENV, numba_available

    if not numba_available():
        return {}
    import os

    os.environ[KERNEL_ENV] = "numba"
    from showctl.preflight import static_checks
    from showctl.show import load_show_dict
    from showctl.sim import simulate
    from showctl.sim.metrics import step_separation

    apf = load_show_dict(_grid_raw(8, "apf"), path="<warm-up apf>")
    bar = load_show_dict(_grid_raw(5, "barrier"), path="<warm-up barrier>")
    rng = np.random.default_rng(0)
    steps: dict[str, Callable[[], Any]] = {
        "simulate_apf": lambda: simulate(apf, duration_s=0.4, kernel="numba"),
        "simulate_barrier": lambda: simulate(bar, duration_s=0.4, kernel="numba"),
        "static_checks": lambda: static_checks(apf),
        "step_separation": lambda: step_separation(rng.uniform(0, 20, (50, 3)),
                                                   np.zeros((50, 3)), 3.0),
    }
    out: dict[str, float] = {}
    for name, fn in steps.items():
        c = time.process_time()
        fn()
        out[f"{name}_cpu_s"] = round(time.process_time() - c, 3)
    return out


if __name__ == "__main__":
    print(json.dumps(warm()))
