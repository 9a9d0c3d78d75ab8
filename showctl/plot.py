"""Figures of a simulated flight (matplotlib, Agg backend, imported only when plotting).

:func:`plot_simulation` draws four panels: the top view of the trajectories with start (circle)
and end (cross) marks, the minimum inter-drone distance over time with ``rho_min`` and ``d``, the
formation error over time (log scale, with the tolerance), and the control effort ``|u|`` over
time (mean and max over drones). The PNG is written atomically.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from showctl.outputs import atomic_output


def plot_simulation(result: Any, path: str | os.PathLike[str], *, title: str = "",
                    rho_min_m: float | None = None, d_m: float | None = None,
                    tolerance_m: float | None = None) -> Path:
    """Draw a :class:`showctl.sim.SimResult` to a PNG file.

    Parameters
    ----------
    result
        The simulation result.
    path
        Output ``.png`` path (written via a temporary file and an atomic rename).
    title
        Figure title.
    rho_min_m, d_m, tolerance_m
        Horizontal reference lines, m (default: from the result's parameters/metrics).

    Returns
    -------
    pathlib.Path
        The written file.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rho_min = result.params.get("rho_min") if rho_min_m is None else rho_min_m
    d = result.params.get("d") if d_m is None else d_m
    tol = result.metrics.get("formation_tolerance_m") if tolerance_m is None else tolerance_m
    fig, axes = plt.subplots(2, 2, figsize=(12, 9))
    ax = axes[0, 0]
    pos = result.pos
    n = pos.shape[1]
    stride = max(1, n // 200)  # at most ~200 tracks, the figure stays readable
    for i in range(0, n, stride):
        ax.plot(pos[:, i, 0], pos[:, i, 1], lw=0.8)
    ax.scatter(pos[0, ::stride, 0], pos[0, ::stride, 1], marker="o", facecolors="none",
               edgecolors="k", s=28, label="start")
    ax.scatter(pos[-1, ::stride, 0], pos[-1, ::stride, 1], marker="x", c="k", s=28, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title("top view" + (f" (every {stride}th drone)" if stride > 1 else ""))
    ax.legend(loc="best", fontsize=8)

    ax = axes[0, 1]
    t = result.step_t_s
    md = np.asarray(result.step_min_distance_m, dtype=float)
    ax.plot(t[1:], md[1:], lw=1.2, label="min distance (within step)")
    if rho_min is not None:
        ax.axhline(rho_min, color="r", ls="--", lw=1, label=f"rho_min = {rho_min:g} m")
    if d is not None:
        ax.axhline(d, color="orange", ls=":", lw=1, label=f"d = {d:g} m")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.set_title("minimum inter-drone distance")
    ax.set_ylim(bottom=0)
    ax.legend(loc="best", fontsize=8)

    ax = axes[1, 0]
    fe = np.maximum(np.asarray(result.formation_error_m), 1e-9)
    ax.semilogy(result.formation_t_s, fe, lw=1.2, label="max_ij |e_i - e_j|")
    if tol is not None:
        ax.axhline(tol, color="g", ls="--", lw=1, label=f"tolerance {tol:g} m")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m")
    ax.set_title("formation error")
    ax.legend(loc="best", fontsize=8)

    ax = axes[1, 1]
    k = len(result.mean_u_m_s2)
    ax.plot(t[:k], result.mean_u_m_s2, lw=1.2, label="mean |u_i|")
    ax.plot(t[:k], result.max_u_m_s2, lw=0.8, alpha=0.7, label="max |u_i|")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("m/s^2")
    ax.set_title("control effort |u|")
    ax.legend(loc="best", fontsize=8)

    if title:
        fig.suptitle(title)
    fig.tight_layout()
    try:
        with atomic_output(path, "wb") as fh:
            fig.savefig(fh, format="png", dpi=110)
    finally:
        plt.close(fig)
    return Path(path)
