"""Preflight: prove a show safe before anyone arms.

* :func:`static_checks`: the show's reference trajectories (guaranteed between samples) and its
  plan (graph, gains, avoidance parameters, takeoff, battery). Used by ``fly`` before arming.
* :func:`closed_loop_checks`: the closed loop simulated from the initial positions, and a seeded
  Monte Carlo over position noise, wind, latency and placement errors.
* :func:`live_checks`: the vehicles themselves (heard, fix, battery, disarmed, at their slots).

Findings are :class:`Finding` objects (check, 1-based drones, time, value, limit, message);
a run is a :class:`PreflightReport`.
"""

from __future__ import annotations

from showctl.preflight.checks import static_checks
from showctl.preflight.closed_loop import MonteCarloSpec, closed_loop_checks
from showctl.preflight.live import live_checks
from showctl.preflight.plan import plan_checks
from showctl.preflight.report import Finding, PreflightReport, format_table, write_json_atomic
from showctl.preflight.static import reference_checks

__all__ = [
    "Finding",
    "MonteCarloSpec",
    "PreflightReport",
    "closed_loop_checks",
    "format_table",
    "live_checks",
    "plan_checks",
    "reference_checks",
    "static_checks",
    "write_json_atomic",
]
