"""Benchmark of ``showctl preflight``'s static checks (prints JSON; not a test).

A 1000-drone, 10-minute show: a 10 x 10 x 10 grid (4 m) that expands to 6 m, turns by 60 degrees,
comes back, and so on (keyframes every 60 s, 20 s holds, min-jerk moves), with a ramped vertical
wave on top (phase along x). Target: the static checks (plan + reference) in under 1 s, timed
with the numba kernels (``SHOWCTL_KERNEL``) beside numpy in the same run. Memory: peak traced
allocation (tracemalloc) of the reference checks for several N on a
shorter show, and its growth exponent against N (1 = linear).

``monitor``: the closed-loop monitor's per-frame separation
(:func:`showctl.sim.metrics.step_separation`: the closest pair and the pairs within the
avoidance distance ``d``) on frames of the same show (the reference's positions at the show's
``--frames`` times, velocities from the reference), through the compiled cell grid beside the
KD-tree in the same run (best of ``--repeat``), with whether the distances and pairs agree bit
for bit, and on how many frames the two name different pairs among equally close ones.

Run: ``python benchmarks/bench_preflight.py [--quick] [--whole]``.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import tracemalloc
from typing import Any

import numpy as np

from showctl.kernel import KERNEL_ENV
from showctl.outputs import dumps_json
from showctl.preflight import reference_checks, static_checks
from showctl.show import load_show_dict


def grid_show(side: int, duration_s: float, spacing_m: float = 4.0) -> Any:
    """A side^3-drone grid show of ``duration_s`` seconds (see the module docstring)."""
    doc = grid_show_dict(side, duration_s, spacing_m)
    return load_show_dict(doc, path=f"<bench {doc['drones']}>")


def grid_show_dict(side: int, duration_s: float, spacing_m: float = 4.0) -> dict[str, Any]:
    """The show file's document of :func:`grid_show`."""
    ax = (np.arange(side) - (side - 1) / 2) * spacing_m
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    base = np.stack([x.ravel(), y.ravel(), z.ravel() + side * spacing_m / 2 + 20.0], axis=1)
    centre = np.array([0.0, 0.0, base[:, 2].mean()])

    def scaled(s: float) -> np.ndarray:
        return centre + (base - centre) * s

    def turned(deg: float, s: float = 1.5) -> np.ndarray:
        a = math.radians(deg)
        rot = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
        return centre + ((base - centre) * s) @ rot.T

    shapes = [scaled(1.0), scaled(1.5), turned(60.0), scaled(1.5)]
    keys = []
    t = 0.0
    k = 0
    while t <= duration_s - 1e-9:
        keys.append(
            {
                "t": t,
                "hold_s": min(20.0, 0.3 * 60.0),
                "offsets": shapes[k % len(shapes)].round(4).tolist(),
            }
        )
        t += 60.0
        k += 1
    n = len(base)
    cols = math.ceil(math.sqrt(n))
    gx = (np.arange(n) % cols - (cols - 1) / 2) * spacing_m
    gy = (np.arange(n) // cols - (cols - 1) / 2) * spacing_m
    slots = np.stack([gx, gy, np.zeros(n)], axis=1)  # a ground grid of start slots
    phase = (base[:, 0] - base[:, 0].min()) / (np.ptp(base[:, 0]) + 1e-9) * 360.0
    return {
        "version": 1,
        "name": f"bench grid {n}",
        "drones": n,
        "initial": slots.round(4).tolist(),
        "graph": {"kind": "knn", "k": 6},
        "formations": keys,
        "motions": [
            {
                "kind": "sinusoid",
                "amplitude_m": [0, 0, 1.0],
                "period_s": 12,
                "phase_deg": phase.round(3).tolist(),
                "t_start_s": 30.0,
                "t_end_s": duration_s - 30.0,
                "ramp_s": 10.0,
            }
        ],
        "duration_s": duration_s,
        "altitude_m": 0.0,
        "safety": {"battery_flight_time_s": 2000},
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="100 drones, 2 minutes (smoke run)")
    ap.add_argument("--repeat", type=int, default=3, help="timed runs per path (best kept)")
    ap.add_argument("--whole", action="store_true",
                    help="also time each stage of `showctl preflight` on the show's file")
    ap.add_argument("--frames", type=int, default=300,
                    help="frames of the closed-loop monitor's figure")
    args = ap.parse_args()
    side, dur = (5, 120.0) if args.quick else (10, 600.0)
    out: dict[str, Any] = {}
    show = grid_show(side, dur)
    os.environ[KERNEL_ENV] = "numba"
    static_checks(grid_show(3, 120.0))  # load the compiled kernels
    walls: dict[str, float] = {}
    cpus: dict[str, float] = {}
    for kernel in ("numpy", "numba"):  # the baseline in the same run
        os.environ[KERNEL_ENV] = kernel
        for _ in range(args.repeat):  # the best of the repeats (a shared machine)
            w, c = time.perf_counter(), time.thread_time()
            rep = static_checks(show)
            w, c = time.perf_counter() - w, time.thread_time() - c
            walls[kernel] = min(walls.get(kernel, math.inf), w)
            cpus[kernel] = min(cpus.get(kernel, math.inf), c)
    wall = walls["numba"]
    out["machine"] = {"cpus": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2)}
    out["static"] = {
        "drones": show.n,
        "duration_s": dur,
        "repeats": args.repeat,
        "wall_s": round(wall, 3),
        "cpu_s": round(cpus["numba"], 3),
        "numpy_wall_s": round(walls["numpy"], 3),
        "numpy_cpu_s": round(cpus["numpy"], 3),
        "speedup_wall": round(walls["numpy"] / wall, 2),
        "speedup_cpu": round(cpus["numpy"] / cpus["numba"], 2),
        "target_s": 1.0,
        "meets_target": wall < 1.0,
        "meets_target_cpu": cpus["numba"] < 1.0,
        "passed": rep.passed,
        "findings": len(rep.findings),
        "failed": rep.failed_checks(),
        "samples": rep.figures["samples"],
        "min_distance_m": rep.figures["min_distance_m"],
        "refined_samples": rep.figures["refined_samples"],
        "refined_pair_samples": rep.figures["refined_pair_samples"],
        "reference_wall_s": round(rep.figures["static_wall_s"], 3),
    }
    out["monitor"] = monitor_figures(show, args.frames, args.repeat)
    sides = (3, 4, 5) if args.quick else (4, 6, 8, 10)
    mem: list[dict[str, float]] = []
    for s in sides:
        sh = grid_show(s, 120.0)
        tracemalloc.start()
        reference_checks(sh)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        mem.append({"drones": sh.n, "peak_mib": round(peak / 2**20, 3)})
    ns = np.log([m["drones"] for m in mem])
    ps = np.log([m["peak_mib"] for m in mem])
    out["memory"] = {
        "path": "compiled (numba)",
        "duration_s": 120.0,
        "runs": mem,
        "growth_exponent": round(float(np.polyfit(ns, ps, 1)[0]), 3),
    }
    if args.whole:
        out["whole_run"] = whole_run(grid_show_dict(side, dur))
    print(dumps_json(out))


def monitor_figures(show: Any, frames: int, repeat: int) -> dict[str, Any]:
    """The closed-loop monitor's ``step_separation`` per frame, compiled grid against the
    KD-tree (the kernel switch), thread CPU and wall time per frame, on ``frames`` reference
    frames of ``show``."""
    import showctl.sim.metrics as metrics

    ts = np.linspace(0.0, float(show.duration_s), frames)
    h, hd, _ = show.reference.sample(ts)
    zone = float(show.controller.avoidance.d)
    res: dict[str, Any] = {"drones": show.n, "frames": frames, "zone_m": zone}
    seps: dict[str, list[Any]] = {}
    for kernel in ("numpy", "numba"):
        os.environ[KERNEL_ENV] = kernel
        metrics.step_separation(h[0], hd[0], zone)  # the compiled grid loaded
        best_w, best_c = math.inf, math.inf
        for _ in range(repeat):
            w, c = time.perf_counter(), time.thread_time()
            seps[kernel] = [metrics.step_separation(h[k], hd[k], zone) for k in range(frames)]
            best_w = min(best_w, time.perf_counter() - w)
            best_c = min(best_c, time.thread_time() - c)
        res[f"{kernel}_ms_per_frame"] = round(1e3 * best_w / frames, 4)
        res[f"{kernel}_cpu_ms_per_frame"] = round(1e3 * best_c / frames, 4)
    res["speedup_cpu"] = round(res["numpy_cpu_ms_per_frame"] / res["numba_cpu_ms_per_frame"], 2)
    pairs = list(zip(seps["numpy"], seps["numba"], strict=True))
    res["same_bits"] = all(
        (a.closest is None) == (b.closest is None)
        and (a.closest is None or a.closest.distance_m == b.closest.distance_m)
        and np.array_equal(a.pairs, b.pairs) and np.array_equal(a.distance_m, b.distance_m)
        and np.array_equal(a.closing_speed_m_s, b.closing_speed_m_s) for a, b in pairs)
    # a rigid grid has many equally close pairs: the grid names the lowest (i, j), the
    # KD-tree its own pick among them (the same distance)
    res["frames_closest_tie_named_differently"] = sum(
        a.closest is not None and b.closest is not None
        and (a.closest.i, a.closest.j) != (b.closest.i, b.closest.j) for a, b in pairs)
    res["frames_with_pairs_in_zone"] = sum(len(a.pairs) > 0 for a in seps["numba"])
    return res


def whole_run(doc: dict[str, Any]) -> dict[str, Any]:
    """Wall and CPU time of each stage of ``showctl preflight FILE`` (what the command does, in
    order, in this process): loading the file, the plan checks, the reference checks, the
    simulated closed loop, the table. The compiled kernels are already loaded."""
    import tempfile
    from pathlib import Path

    import yaml

    from showctl.preflight import closed_loop_checks, plan_checks
    from showctl.preflight.report import format_report
    from showctl.show import load_show

    stages: dict[str, dict[str, float]] = {}

    def timed(name: str, fn: Any) -> Any:
        w, c = time.perf_counter(), time.process_time()
        res = fn()
        stages[name] = {"wall_s": round(time.perf_counter() - w, 3),
                        "cpu_s": round(time.process_time() - c, 3)}
        return res

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(yaml.safe_dump(doc, default_flow_style=None))
        show = timed("load_show", lambda: load_show(path))
        rep = timed("plan_checks", lambda: plan_checks(show))
        rep.extend(timed("reference_checks", lambda: reference_checks(show)))
        rep.extend(timed("closed_loop_checks", lambda: closed_loop_checks(show)))
        timed("format_report", lambda: format_report(rep, show))
    total = sum(v["wall_s"] for v in stages.values())
    return {"stages": stages, "wall_s": round(total, 3), "findings": len(rep.findings),
            "failed": rep.failed_checks()}


if __name__ == "__main__":
    main()
