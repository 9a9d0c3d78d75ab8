"""Fly's preflight gate: the whole preflight, with the fleet's limits and latency, before arming.

What fly runs before it arms anything:

1. the plan and reference checks (:func:`showctl.preflight.static_checks`);
2. the simulated closed loop (:func:`showctl.preflight.closed_loop_checks`) with the fleet's real
   limits (read from the vehicles' parameters, :data:`LIMIT_PARAMETERS`, the lower of those and
   the show's ``limits``) and the link's measured latency plus the autopilot's velocity-loop lag
   (:class:`showctl.sim.plant.VehicleResponse`);
3. the live checks (in :mod:`showctl.flight.sequence`, which owns the fleet).

What the closed loop simulates is what fly flies:

* **From where the show clock starts**: the show phase from the start positions at show height
  (:func:`showctl.preflight.closed_loop.hold_positions_m`: over each start slot at the first
  formation's height, at rest), as fly holds the drones before the show clock and as the
  report's ``predicted`` figures are simulated; the same thresholds
  (:func:`showctl.control.safety.safety_thresholds`) and the same phase as ``showctl
  preflight`` (``sim.phase`` of the figures says so). The takeoff before it is flown by each
  autopilot's own takeoff command, in waves of slots at least ``2 rho_min`` apart
  (:func:`showctl.flight.placement.takeoff_waves`), at most at the show's climb speed; it is
  checked by the plan checks ``takeoff`` and ``battery`` (:mod:`showctl.preflight.plan`), not
  here: a fast climb to the first formation is not the show's vertical speed.
* **Through the setpoint mode flown** (``setpoint``): with ``full-state`` (fly's default) the
  law closes its loop on the commanded state, a double integrator of its own acceleration, and
  the vehicle's lag and the link's latency are taken out of that loop by the model of the
  vehicle and the lead (:mod:`showctl.flight.commanded`); the simulated vehicles of the law's
  loop are then the ideal ones (``sim.plant`` with lag and latency 0), the barrier (``method:
  barrier``) still assuming the measured response. With ``velocity``, ``acceleration``,
  ``velocity+accel`` or no mode given the law acts through the lag and the latency: the
  simulated vehicles have them (a law whose gains do not tolerate the lag shows it here as
  growing oscillation).

Any finding refuses to arm unless its check id is in the operator's ignore list
(``--ignore-check ID,...``; ids from :data:`showctl.preflight.CHECK_IDS`); the report records what
was ignored.

With ``controller.avoidance.method: barrier`` the reference path's ``min_distance`` findings whose
limit is at most the barrier's guaranteed distance (``SafetyThresholds.guaranteed_m``), and every
``closing_speed`` finding (APF's braking room), are superseded by the guarantee: the reference
paths are what the controller is asked to follow, the barrier is what it flies, and the simulated
closed loop (``sim_collision``, ``sim_min_distance``) still judges what it flies. They become
warnings. A reference ``min_distance`` finding above the guaranteed distance (e.g.
``safety.min_distance_m`` 3 m with ``keep_m`` 1 m) still refuses.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from showctl.control.safety import SafetyThresholds, safety_thresholds
from showctl.errors import UsageError
from showctl.link.fleet import Key
from showctl.link.messages import FULL_STATE
from showctl.link.params import FleetParams
from showctl.preflight.checks import static_checks
from showctl.preflight.closed_loop import closed_loop_checks
from showctl.preflight.report import CHECK_IDS, Finding
from showctl.show.model import Show
from showctl.sim.plant import VehicleResponse

LIMIT_PARAMETERS: Mapping[str, tuple[tuple[str, str, float], ...]] = {
    "px4": (
        ("MPC_XY_VEL_MAX", "max_horizontal_speed_m_s", 1.0),
        ("MPC_Z_VEL_MAX_UP", "max_vertical_speed_m_s", 1.0),
        ("MPC_Z_VEL_MAX_DN", "max_vertical_speed_m_s", 1.0),
        ("MPC_ACC_HOR_MAX", "max_horizontal_accel_m_s2", 1.0),
        ("MPC_ACC_UP_MAX", "max_vertical_accel_m_s2", 1.0),
        ("MPC_ACC_DOWN_MAX", "max_vertical_accel_m_s2", 1.0),
    ),
    "ardupilot": (
        ("WPNAV_SPEED", "max_horizontal_speed_m_s", 0.01),
        ("WPNAV_SPEED_UP", "max_vertical_speed_m_s", 0.01),
        ("WPNAV_SPEED_DN", "max_vertical_speed_m_s", 0.01),
        ("WPNAV_ACCEL", "max_horizontal_accel_m_s2", 0.01),
        ("WPNAV_ACCEL_Z", "max_vertical_accel_m_s2", 0.01),
    ),
}
"""Per autopilot: (parameter, :class:`showctl.show.model.LimitsSpec` field, scale to SI). PX4:
the multicopter position controller's ``MPC_*`` (m/s, m/s^2); ArduCopter: ``WPNAV_*`` (cm/s,
cm/s^2), which bound the position controller (``PSC_*``) in GUIDED velocity control. A field takes
the lowest of its parameters over every vehicle (up and down speeds: the slower)."""


# --- limits and response ---------------------------------------------------------------------
@dataclass(frozen=True)
class FleetLimits:
    """The fleet's motion limits (the lowest over vehicles; None: no vehicle reported it), SI.

    ``per_vehicle`` maps a vehicle's name to ``{parameter: value as reported}``; ``missing``
    lists ``"sysid 3: WPNAV_ACCEL_Z"`` for parameters a vehicle did not answer.
    """

    max_horizontal_speed_m_s: float | None = None
    max_vertical_speed_m_s: float | None = None
    max_horizontal_accel_m_s2: float | None = None
    max_vertical_accel_m_s2: float | None = None
    per_vehicle: dict[str, dict[str, float]] = field(default_factory=dict)
    missing: tuple[str, ...] = ()


def read_fleet_limits(params: FleetParams, keys: Sequence[Key]) -> FleetLimits:
    """Read :data:`LIMIT_PARAMETERS` from every vehicle and take the lowest of each field."""
    fleet = params.fleet
    wanted = {k: [p[0] for p in LIMIT_PARAMETERS.get(fleet.vehicles[k].autopilot.name, ())]
              for k in keys}
    params.read(wanted)
    low: dict[str, float] = {}
    per: dict[str, dict[str, float]] = {}
    missing: list[str] = []
    for k in keys:
        v = fleet.vehicles[k]
        per[v.name()] = {}
        for name, fld, scale in LIMIT_PARAMETERS.get(v.autopilot.name, ()):
            val = params.get(k, name)
            if val is None or not math.isfinite(val) or val <= 0:
                missing.append(f"{v.name()}: {name}")
                continue
            per[v.name()][name] = val
            low[fld] = min(low.get(fld, math.inf), val * scale)
    return FleetLimits(**low, per_vehicle=per, missing=tuple(missing))


def show_with_limits(show: Show, lim: FleetLimits) -> Show:
    """``show`` with its ``limits`` lowered to the fleet's (never raised)."""
    old = show.limits
    new: dict[str, float] = {}
    for fld in ("max_horizontal_speed_m_s", "max_vertical_speed_m_s",
                "max_horizontal_accel_m_s2", "max_vertical_accel_m_s2"):
        v = getattr(lim, fld)
        if v is not None and v < float(getattr(old, fld)):
            new[fld] = float(v)
    return show if not new else replace(show, limits=replace(old, **new))


def measured_response(
    params: FleetParams, keys: Sequence[Key], dt_s: float, show: Show
) -> VehicleResponse:
    """The fleet's lag and latency: the slowest autopilot's velocity-loop lag
    (``Autopilot.response_lag_s``), and the worst vehicle's median parameter round trip plus one
    loop period (a position is up to a period old when the loop reads it) as the latency; never
    below what the show's barrier already assumes; the loss rate measured so far (``loss``)."""
    fleet = params.fleet
    av = show.controller.avoidance
    lag = max([float(getattr(fleet.vehicles[k].autopilot, "response_lag_s", 0.0)) for k in keys]
              or [0.0])
    rtts = [sorted(r)[len(r) // 2] for k in keys if (r := params.rtt_s.get(k))]
    latency = (max(rtts) if rtts else 0.0) + dt_s
    if av.method == "barrier":
        lag = max(lag, float(av.lag_s))
        latency = max(latency, float(av.latency_s))
    # the link's loss rate (sequence gaps of what was heard so far; the uplink's is taken as
    # the same): the barrier checks its commands held through the p99.9 run of lost setpoints
    lost, heard = fleet.messages_lost(), fleet.messages_received()
    loss = min(0.9, lost / (lost + heard)) if lost + heard > 0 else 0.0
    return VehicleResponse(lag_s=lag, latency_s=latency, loss=loss)


# --- the gate --------------------------------------------------------------------------------
def parse_ignore_checks(values: Sequence[str] | None) -> tuple[str, ...]:
    """``--ignore-check ID,...`` (repeatable) as check ids; an unknown id is a one-line
    :class:`~showctl.errors.UsageError` naming it and the known ones."""
    out: list[str] = []
    for text in values or ():
        for part in text.split(","):
            cid = part.strip()
            if not cid:
                continue
            if cid not in CHECK_IDS:
                raise UsageError(
                    f"--ignore-check: unknown check id {cid!r}; expected one of "
                    + ", ".join(sorted(CHECK_IDS))
                )
            if cid not in out:
                out.append(cid)
    return tuple(out)


def superseded(f: Finding, th: SafetyThresholds) -> bool:
    """Whether a reference finding is superseded by the barrier's guarantee (module doc)."""
    if th.method != "barrier" or th.guaranteed_m is None:
        return False
    if f.check == "closing_speed":
        return True
    return f.check == "min_distance" and f.limit is not None and f.limit <= th.guaranteed_m + 1e-9


@dataclass(frozen=True)
class GateResult:
    """What the gate found.

    Attributes
    ----------
    blocking
        Findings that refuse to arm.
    ignored
        Findings the operator chose to fly past (``--ignore-check``).
    warnings
        Findings superseded by the barrier's guarantee (reported, not refusing).
    show
        The show as simulated (limits lowered to the fleet's).
    response
        The vehicle response simulated.
    figures
        The closed loop's figures (``sim``) and the limits and response used.
    """

    blocking: tuple[Finding, ...]
    ignored: tuple[Finding, ...]
    warnings: tuple[Finding, ...]
    show: Show
    response: VehicleResponse | None
    figures: dict[str, Any]

    @property
    def passed(self) -> bool:
        return not self.blocking


def gate_checks(
    show: Show,
    *,
    limits: FleetLimits | None = None,
    response: VehicleResponse | None = None,
    ignore: Iterable[str] = (),
    dt_s: float | None = None,
    setpoint: str | None = None,
) -> GateResult:
    """Static, plan and simulated closed-loop checks with the fleet's limits and response,
    through the setpoint mode flown (``setpoint``, fly's ``--setpoint``; None: the lag and
    latency in the law's loop), from the start positions at show height (module docstring)."""
    ign = set(ignore)
    th = safety_thresholds(show)
    flown = show if limits is None else show_with_limits(show, limits)
    rep = static_checks(show)
    kw: dict[str, Any] = {} if dt_s is None else {"dt_s": dt_s}
    if setpoint == FULL_STATE and response is not None:
        kw["plant"] = VehicleResponse()  # the commanded state: the model takes the lag out
    loop = closed_loop_checks(flown, response=response, **kw)
    blocking: list[Finding] = []
    ignored: list[Finding] = []
    warnings: list[Finding] = []
    for f in list(loop.findings) + list(rep.findings):  # what it flies first
        if superseded(f, th):
            warnings.append(f)
        elif f.check in ign:
            ignored.append(f)
        else:
            blocking.append(f)
    figures: dict[str, Any] = {"sim": loop.figures.get("sim")}
    if limits is not None:
        figures["fleet_limits"] = limits
        figures["limits_simulated"] = flown.limits
    figures["response"] = response
    figures["setpoint"] = setpoint
    return GateResult(tuple(blocking), tuple(ignored), tuple(warnings), flown, response, figures)
