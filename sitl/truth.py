"""Ground truth: what really happened, sampled at a fixed sim-time rate.

Format (the dict returned by ``Emulator.truth()`` and the arrays of the ``.npz`` written to
``truth_path``; CSV when the path ends in ``.csv``):

===============  ==============  ==========================================================
key              shape / dtype   meaning
===============  ==============  ==========================================================
``t_s``          (T,) float      sim time since boot, s
``pos_enu_m``    (T, N, 3)       true positions, world ENU about ``home``, m (z up, 0 ground)
``vel_enu_m_s``  (T, N, 3)       true velocities, world ENU, m/s
``armed``        (T, N) bool     motors armed
``mode``         (T, N) str      the flavour's mode name (``"OFFBOARD"``, ``"GUIDED"``, ...)
``landed``       (T, N) bool     on the ground
``rgb``          (T, N, 3) u8    LED colour (ArduPilot LED_CONTROL), 0 0 0 when never set
``battery``      (T, N) float    remaining battery fraction 0..1
``sysid``        (N,) int        MAVLink system id of each vehicle
``network``      (N,) int        network index of each vehicle
``start_enu_m``  (N, 3)          where each vehicle booted (its local NED origin), world ENU
``home``         (3,)            lat deg, lon deg, alt m AMSL of the world ENU origin
``flavor``       ()  str         ``"px4"`` or ``"ardupilot"``
===============  ==============  ==========================================================

The CSV has one row per (time, vehicle): ``t_s,vehicle,sysid,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,
armed,mode,landed,r,g,b,battery``.
"""

from __future__ import annotations

import csv
import threading
from pathlib import Path
from typing import Any

import numpy as np


class TruthRecorder:
    """Collects samples; thread-safe snapshot for readers in other threads.

    Parameters
    ----------
    max_samples
        Keep at most this many samples (oldest dropped); None keeps all.
    """

    def __init__(self, max_samples: int | None = None) -> None:
        self._lock = threading.Lock()
        self._t: list[float] = []
        self._rows: list[tuple[np.ndarray, ...]] = []
        self._modes: list[list[str]] = []
        self.max_samples = max_samples

    def record(
        self,
        t_s: float,
        pos: np.ndarray,
        vel: np.ndarray,
        armed: np.ndarray,
        modes: list[str],
        landed: np.ndarray,
        rgb: np.ndarray,
        battery: np.ndarray,
    ) -> None:
        """Append one sample (arrays are copied)."""
        with self._lock:
            self._t.append(float(t_s))
            self._rows.append(
                (pos.copy(), vel.copy(), armed.copy(), landed.copy(), rgb.copy(), battery.copy())
            )
            self._modes.append(list(modes))
            if self.max_samples is not None and len(self._t) > self.max_samples:
                del self._t[0], self._rows[0], self._modes[0]

    def history(self, static: dict[str, Any]) -> dict[str, Any]:
        """All samples as stacked arrays plus the ``static`` per-vehicle keys."""
        with self._lock:
            t = np.array(self._t)
            rows = list(self._rows)
            modes = [list(m) for m in self._modes]
        n = len(static["sysid"])
        if rows:
            cols = list(zip(*rows, strict=True))
            pos, vel, armed, landed, rgb, batt = (np.stack(c) for c in cols)
        else:
            pos = vel = np.zeros((0, n, 3))
            armed = landed = np.zeros((0, n), dtype=bool)
            rgb = np.zeros((0, n, 3), dtype=np.uint8)
            batt = np.zeros((0, n))
        out = {
            "t_s": t,
            "pos_enu_m": pos,
            "vel_enu_m_s": vel,
            "armed": armed,
            "mode": np.array(modes, dtype=str).reshape(len(t), n),
            "landed": landed,
            "rgb": rgb,
            "battery": batt,
        }
        out.update(static)
        return out


def write_truth(path: str | Path, hist: dict[str, Any]) -> Path:
    """Write a truth history to ``path`` (``.csv`` -> CSV, anything else -> ``.npz``)."""
    p = Path(path)
    if p.suffix.lower() == ".csv":
        with p.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(
                ["t_s", "vehicle", "sysid", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
                 "armed", "mode", "landed", "r", "g", "b", "battery"]
            )
            for k, t in enumerate(hist["t_s"]):
                for i in range(len(hist["sysid"])):
                    pos, vel = hist["pos_enu_m"][k, i], hist["vel_enu_m_s"][k, i]
                    rgb = hist["rgb"][k, i]
                    w.writerow(
                        [f"{t:.3f}", i, int(hist["sysid"][i]), *(f"{x:.3f}" for x in pos),
                         *(f"{x:.3f}" for x in vel), int(hist["armed"][k, i]), hist["mode"][k, i],
                         int(hist["landed"][k, i]), *(int(c) for c in rgb),
                         f"{hist['battery'][k, i]:.4f}"]
                    )
        return p
    if p.suffix.lower() != ".npz":
        p = p.with_suffix(p.suffix + ".npz") if p.suffix else p.with_suffix(".npz")
    arrays: dict[str, Any] = {k: np.asarray(v) for k, v in hist.items()}
    np.savez_compressed(p, **arrays)
    return p
