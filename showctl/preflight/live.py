"""Live checks: are the vehicles themselves ready for this show? (used by ``fly`` before arming)

Input is what the fleet (``showctl.link``) knows of each vehicle, as
:class:`showctl.vehicle_status.VehicleStatus` snapshots. Each show drone must have a vehicle that
was heard recently (HEARTBEAT and position), has a 3D GPS fix, a battery above
``safety.min_battery_pct``, is disarmed and on the ground, stands at its start slot within
``safety.slot_tolerance_m`` (show frame, m), and runs an autopilot showctl can fly (PX4 or
ArduPilot, the one asked for if any).

This package does not import :mod:`showctl.flight` at module level (fly's gate imports preflight):
what it uses of the flight stack (the assignment, the link-loss forecast) is imported where it is
called, and the vehicles' parameters are read by :mod:`showctl.link.params`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from showctl.preflight.report import CheckId, Finding, PreflightReport
from showctl.show.model import Show
from showctl.vehicle_status import VehicleStatus

if TYPE_CHECKING:
    from showctl.control.safety import SafetyThresholds
    from showctl.flight.failsafe import (
        FailsafeCheck,
        LinkLossAction,
        LinkLossForecast,
        SimulatedFlight,
    )
    from showctl.sim.plant import VehicleResponse

MAX_HEARTBEAT_AGE_S = 3.0
"""A vehicle whose last HEARTBEAT is older than this is not heard, s (PX4/ArduPilot send 1 Hz)."""
MAX_POSITION_AGE_S = 1.0
"""A position older than this is stale, s."""
GPS_FIX_3D = 3
SUPPORTED_AUTOPILOTS = ("px4", "ardupilot")

LIVE_CHECKS: tuple[CheckId, ...] = (
    "vehicle_missing",
    "heartbeat",
    "position",
    "gps_fix",
    "battery_level",
    "armed",
    "landed",
    "slot",
    "autopilot",
)
"""Names of the live checks, in the order they are reported per drone."""


def live_checks(
    show: Show,
    statuses: Sequence[VehicleStatus],
    assignment: np.ndarray | Sequence[int] | None = None,
    *,
    flavor: str = "auto",
    max_heartbeat_age_s: float = MAX_HEARTBEAT_AGE_S,
    max_position_age_s: float = MAX_POSITION_AGE_S,
) -> list[Finding]:
    """Check the vehicles that are to fly the show.

    Parameters
    ----------
    show
        The loaded show (its ``safety`` block gives the thresholds, ``initial_enu_m`` the slots).
    statuses
        What the fleet knows of each vehicle.
    assignment
        ``assignment[k]``: index into ``statuses`` of the vehicle flying show drone ``k``
        (0-based), ``-1`` for none; None assigns as fly does
        (:func:`showctl.flight.placement.assign_statuses`: fixed sysids, then optimal
        assignment on the start slots).
    flavor
        ``"auto"`` (PX4 or ArduPilot), ``"px4"`` or ``"ardupilot"``: the autopilot required.
    max_heartbeat_age_s, max_position_age_s
        Freshness limits, s.

    Returns
    -------
    list of Finding
        Empty when every vehicle is ready. ``drones`` are 1-based show drones; ``t_s`` is None
        (these are not moments of the show).
    """
    s = show.safety
    if assignment is None:
        from showctl.flight.placement import assign_statuses  # fly's assignment, when called

        asg = assign_statuses(show, statuses)
    else:
        asg = np.asarray(assignment, dtype=np.int64).reshape(-1)
        if len(asg) != show.n:
            raise ValueError(f"expected an assignment of {show.n} entries, got {len(asg)}")
    slots = np.asarray(show.initial_enu_m, dtype=float)
    out: list[Finding] = []
    seen: dict[int, int] = {}
    for i in range(show.n):
        k = int(asg[i])
        want = show.drones[i].sysid
        if k < 0 or k >= len(statuses):
            who = f"sysid {want}" if want is not None else "a vehicle"
            out.append(
                Finding("vehicle_missing", (i + 1,), None, None, None,
                        f"drone {i + 1}: no vehicle ({who} expected) was heard")
            )
            continue
        if k in seen:
            out.append(
                Finding("vehicle_missing", (seen[k] + 1, i + 1), None, None, None,
                        f"drones {seen[k] + 1} and {i + 1} are assigned the same vehicle")
            )
            continue
        seen[k] = i
        out += _vehicle_findings(i, statuses[k], slots[i], s, flavor,
                                 max_heartbeat_age_s, max_position_age_s)
    return out


def _vehicle_findings(
    i: int, v: VehicleStatus, slot: np.ndarray, s: object, flavor: str,
    max_hb: float, max_pos: float,
) -> list[Finding]:
    from showctl.show.model import SafetySpec

    assert isinstance(s, SafetySpec)
    d = (i + 1,)
    who = f"drone {i + 1} (sysid {v.sysid}" + (f", network {v.network})" if v.network else ")")
    out: list[Finding] = []
    if not v.heartbeat_age_s <= max_hb:
        out.append(Finding("heartbeat", d, None, v.heartbeat_age_s, max_hb,
                           f"{who}: last heartbeat {v.heartbeat_age_s:.3g} s ago", "s"))
    if v.pos_show_m is None or not v.position_age_s <= max_pos:
        age = v.position_age_s
        what = "no position" if v.pos_show_m is None else f"position {age:.3g} s old"
        out.append(Finding("position", d, None, age, max_pos, f"{who}: {what}", "s"))
    if v.gps_fix_type is None or v.gps_fix_type < GPS_FIX_3D:
        fix = "no GPS report" if v.gps_fix_type is None else f"GPS fix type {v.gps_fix_type}"
        out.append(
            Finding("gps_fix", d, None,
                    None if v.gps_fix_type is None else float(v.gps_fix_type), float(GPS_FIX_3D),
                    f"{who}: {fix}, a 3D fix (3) is required")
        )
    if v.battery_pct is None or v.battery_pct < s.min_battery_pct:
        lvl = "battery level unknown" if v.battery_pct is None else f"battery {v.battery_pct:.3g} %"
        out.append(Finding("battery_level", d, None, v.battery_pct, s.min_battery_pct,
                           f"{who}: {lvl}, at least {s.min_battery_pct:g} % required", "%"))
    if v.armed:
        out.append(Finding("armed", d, None, 1.0, 0.0,
                           f"{who} is already armed (mode {v.mode or '?'})"))
    if not v.landed:
        out.append(Finding("landed", d, None, None, None,
                           f"{who} is not on the ground (mode {v.mode or '?'})"))
    if v.pos_show_m is not None:
        off = float(np.linalg.norm(np.asarray(v.pos_show_m, dtype=float) - slot))
        if off > s.slot_tolerance_m:
            p = np.asarray(v.pos_show_m, dtype=float)
            out.append(
                Finding("slot", d, None, off, s.slot_tolerance_m,
                        f"{who} stands {off:.3g} m from its start slot "
                        f"({slot[0]:.4g}, {slot[1]:.4g}, {slot[2]:.4g}) at "
                        f"({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g})", "m")
            )
    if v.autopilot not in SUPPORTED_AUTOPILOTS:
        out.append(Finding("autopilot", d, None, None, None,
                           f"{who}: autopilot '{v.autopilot}' is not supported (PX4 or ArduPilot)"))
    elif flavor != "auto" and v.autopilot != flavor:
        out.append(Finding("autopilot", d, None, None, None,
                           f"{who} runs {v.autopilot}, {flavor} was asked for"))
    return out


# --- the vehicles' own link-loss failsafe ----------------------------------------------------
LINK_LOSS_CHECK: CheckId = "link_loss"
"""Check id of the link-loss forecast."""
FAILSAFE_CHECK: CheckId = "failsafe"
"""Check id of the vehicles' failsafe parameters (live)."""
POLICIES: tuple[LinkLossAction, ...] = ("rtl", "land")
"""Every policy the firmwares offer here (:class:`showctl.flight.failsafe.LinkLossPolicy`)."""


@dataclass(frozen=True)
class EstimateError:
    """How far a firmware's own estimate puts a vehicle off where it believes it is, flying a
    position target (its return home is one), as the stationary statistics of its estimator.

    Attributes
    ----------
    vel_std_m_s, vel_tau_s
        The velocity estimate's error: a Gauss-Markov walk, stationary std (m/s) and correlation
        time (s). The velocity loop tracks the estimate, so the position loop (gain ``kp_per_s``,
        1/s) holds the truth off its target by a filtered copy of it.
    pos_std_m
        The position estimate's own error, m (the vehicle flies to its estimate of the target).
    kp_per_s
        The horizontal position loop's gain, 1/s.
    """

    vel_std_m_s: float
    vel_tau_s: float
    pos_std_m: float
    kp_per_s: float

    @property
    def std_m(self) -> float:
        """One vehicle's true position off its believed one, per horizontal axis, m: the walk
        through the position loop (de/dt = -kp e + b: variance ``s^2 tau / (kp (1 + kp
        tau))``) and the position estimate's error, independent."""
        s, tau, kp = self.vel_std_m_s, self.vel_tau_s, self.kp_per_s
        walk = s * s * tau / (kp * (1.0 + kp * tau)) if s > 0 else 0.0
        return math.sqrt(walk + self.pos_std_m**2)

    def spread_m(self, k_sigma: float = 3.0) -> float:
        """``k_sigma`` standard deviations of two vehicles' relative error along their line
        (independent vehicles: sqrt(2) of one's), m."""
        return k_sigma * math.sqrt(2.0) * self.std_m


ESTIMATE_ERROR: dict[str, EstimateError] = {
    "px4": EstimateError(vel_std_m_s=0.26, vel_tau_s=3.0, pos_std_m=0.19, kp_per_s=0.95),
    "ardupilot": EstimateError(vel_std_m_s=0.0, vel_tau_s=1.0, pos_std_m=0.0, kp_per_s=1.0),
}
"""Per firmware. PX4 v1.16 SIH (EKF2), fitted on a recorded flight against SIH's GPS (the truth
plus white noise, 0.2 m and 0.06-0.077 m/s): the velocity estimate errs by 0.25-0.28 m/s (std,
correlation time 1.5-3.9 s), the position estimate by 0.18-0.20 m (its correlated part,
correlation time 4-5 s); MPC_XY_P 0.95 (the default). ArduCopter: its recorded flight holds its
position at zero velocity (no walk measured), so none is assumed. So a forecast flown by PX4
comes true within ``spread_m()`` (3 sigma: 1.28 m) below its figure, not to the centimetre."""


@dataclass(frozen=True)
class LinkLossReport:
    """The forecast of a total loss of the ground station for a show, for one firmware.

    Attributes
    ----------
    action
        The show's ``safety.link_loss.action``.
    autopilot
        The firmware forecast (``px4`` or ``ardupilot``: their reactions and speeds).
    forecast
        The configured policy's worst moment (:class:`showctl.flight.failsafe.LinkLossForecast`).
    alternatives
        The worst minimum distance of every firmware policy forecast, m (the configured one
        always; the others only when the configured one breaks a threshold).
    thresholds
        The show's :class:`showctl.control.safety.SafetyThresholds`.
    """

    action: str
    autopilot: str
    forecast: LinkLossForecast
    alternatives: dict[str, float]
    thresholds: SafetyThresholds

    @property
    def rho_min_m(self) -> float:
        return self.thresholds.rho_min_m

    @property
    def verdict(self) -> str:
        """``ok``, ``below_min_distance`` or ``collision`` (:meth:`SafetyThresholds.classify`)."""
        return self.thresholds.classify(self.forecast.min_distance_m)

    @property
    def safe(self) -> bool:
        """The configured policy keeps every pair at least rho_min apart: a loss of the ground
        station is a contingency, judged by collision, not by the show's planning margin
        ``safety.min_distance_m`` (the verdict says when it comes below that)."""
        return self.verdict != "collision"

    @property
    def any_safe(self) -> bool:
        """Some policy the firmware offers keeps every pair that far apart."""
        return any(self.thresholds.classify(v) != "collision"
                   for v in self.alternatives.values())

    def message(self) -> str:
        """One sentence for the operator."""
        f = self.forecast
        th = self.thresholds
        head = (
            f"a total loss of the ground station at t = {f.loss_t_s:.1f} s ({self.autopilot}, "
            f"link_loss {self.action}) brings drones {f.drones[0]} and {f.drones[1]} to "
            f"{f.min_distance_m:.3g} m at t = {f.at_t_s:.1f} s"
        )
        if self.verdict == "below_min_distance":
            return f"{head} (below {th.min_distance_label()}, above rho_min)"
        if self.safe:
            return head
        head = f"{head}, below {th.rho_min_label()}"
        if self.any_safe:
            best = max(self.alternatives, key=lambda k: self.alternatives[k])
            return (f"{head}; safety.link_loss.action: {best} keeps "
                    f"{self.alternatives[best]:.3g} m")
        return (f"{head}; no policy the firmware offers keeps this show safe: " + ", ".join(
            f"{k} {v:.3g} m" for k, v in sorted(self.alternatives.items())))

    def finding(self) -> Finding | None:
        """A ``link_loss`` finding when the configured policy ends below rho_min."""
        if self.safe:
            return None
        f = self.forecast
        return Finding(LINK_LOSS_CHECK, f.drones, f.loss_t_s, f.min_distance_m,
                       self.thresholds.rho_min_m, self.message(), "m")

    @property
    def spread_m(self) -> float:
        """How far below the forecast the truth may come from the firmware's estimate error
        alone (:data:`ESTIMATE_ERROR`, 3 sigma of two vehicles' relative error), m."""
        err = ESTIMATE_ERROR.get(self.autopilot)
        return 0.0 if err is None else err.spread_m()

    @property
    def min_distance_low_m(self) -> float:
        """The forecast's minimum less :attr:`spread_m`: the low end of what a flight of this
        firmware may show after the loss, m."""
        return max(0.0, self.forecast.min_distance_m - self.spread_m)

    def figures(self) -> dict[str, object]:
        """JSON-friendly figures (SI units in the names)."""
        f = self.forecast
        out: dict[str, object] = {
            "autopilot": self.autopilot, "action": self.action,
            "min_distance_m": f.min_distance_m, "loss_t_s": f.loss_t_s,
            "min_distance_low_m": self.min_distance_low_m, "estimate_spread_m": self.spread_m,
            "drones": list(f.drones), "at_t_s": f.at_t_s, "verdict": self.verdict,
            "alternatives_m": dict(self.alternatives),
        }
        if f.rtl is not None:
            out["rtl_altitudes_m"] = [float(a) for a in f.rtl.altitudes_m]
            out["rtl_land_delay_s"] = f.rtl.land_delay_s
            out["rtl_windows"] = f.rtl.rows()  # [{start_s, altitudes_m}]: one row without windows
            out["rtl_switch_s"] = f.rtl.switch_s
        return out


def link_loss_report(
    show: Show,
    *,
    autopilot: str = "px4",
    response: VehicleResponse | None = None,
    every_s: float = 1.0,
    flight: SimulatedFlight | None = None,
) -> LinkLossReport:
    """Forecast the show's link-loss policy for ``autopilot``; when it ends below rho_min,
    every other policy too (to say which one would do, or that none does)."""
    from dataclasses import replace

    from showctl.control.safety import safety_thresholds
    from showctl.flight.failsafe import link_loss_forecast, policy_of, simulated_flight

    policy = policy_of(show)
    th = safety_thresholds(show)
    fl = flight or simulated_flight(show, response)
    configured = link_loss_forecast(show, autopilot=autopilot, policy=policy, every_s=every_s,
                                    flight=fl)
    alternatives: dict[str, float] = {policy.action: configured.min_distance_m}
    if th.classify(configured.min_distance_m) == "collision":
        for action in POLICIES:
            if action not in alternatives:
                fc = link_loss_forecast(show, autopilot=autopilot, every_s=every_s, flight=fl,
                                        policy=replace(policy, action=action))
                alternatives[action] = fc.min_distance_m
    return LinkLossReport(policy.action, autopilot, configured, alternatives, th)


def link_loss_checks(
    show: Show,
    autopilots: Sequence[str] = ("px4", "ardupilot"),
    *,
    response: VehicleResponse | None = None,
    every_s: float = 1.0,
) -> tuple[PreflightReport, dict[str, LinkLossReport]]:
    """The ``link_loss`` check: the forecast for every firmware in ``autopilots`` (one finding
    each that ends below rho_min); figures ``link_loss`` (the worst firmware's, with
    ``per_autopilot``)."""
    from showctl.flight.failsafe import simulated_flight

    fl = simulated_flight(show, response)
    reports = {ap: link_loss_report(show, autopilot=ap, every_s=every_s, flight=fl)
               for ap in autopilots}
    rep = PreflightReport(checks=[LINK_LOSS_CHECK])
    for r in reports.values():
        f = r.finding()
        if f is not None:
            rep.findings.append(f)
    if reports:
        worst = min(reports.values(), key=lambda r: r.forecast.min_distance_m)
        rep.figures["link_loss"] = worst.figures() | {
            "per_autopilot": {ap: r.figures() for ap, r in reports.items()}}
    return rep, reports


def failsafe_wanted(show: Show, report: LinkLossReport) -> list[dict[str, float]]:
    """Per show drone: the failsafe parameters its vehicle must hold for the show's policy."""
    from showctl.flight.failsafe import plan_parameters, policy_of

    policy = policy_of(show)
    plan = report.forecast.rtl
    return [plan_parameters(report.autopilot, policy, plan, i) for i in range(show.n)]


def failsafe_findings(checks: Sequence[FailsafeCheck], drones: Sequence[int]) -> list[Finding]:
    """A ``failsafe`` finding for every vehicle whose parameters differ from the policy
    (``drones``: 1-based show drone of each check)."""
    return [Finding(FAILSAFE_CHECK, (d,), None, None, None,
                    "failsafe parameters differ from safety.link_loss: " + c.problem())
            for c, d in zip(checks, drones, strict=True) if not c.ok]

