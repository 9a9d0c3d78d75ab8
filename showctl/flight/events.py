"""The flight's typed events (see :mod:`showctl.events`), logged on ``showctl.flight``.

Levels: DEBUG for progress and refusal details (``--verbose``), INFO for the sequence, WARNING for
what goes wrong (vehicle texts, refusals, lost vehicles, geofence, abort), ERROR for a failed
flight. ``--quiet`` shows warnings and errors only.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import ClassVar

from showctl.events import Event

LOGGER = logging.getLogger("showctl.flight")
"""The logger every flight event goes through."""


@dataclass(frozen=True)
class WaitingForVehicles(Event):
    """Discovery started."""

    count: int
    networks: tuple[str, ...]

    def text(self) -> str:
        return f"waiting for {self.count} vehicles on " + ", ".join(self.networks)


@dataclass(frozen=True)
class VehicleText(Event):
    """A STATUSTEXT worth showing (severity <= warning, or an arming/failsafe reason)."""

    level: ClassVar[int] = logging.WARNING
    vehicle: str
    severity: int
    message_text: str

    def text(self) -> str:
        return f"{self.vehicle}: {self.message_text}"


@dataclass(frozen=True)
class CommandRefused(Event):
    """A COMMAND_ACK that is not ACCEPTED (once per vehicle, command and result)."""

    level: ClassVar[int] = logging.WARNING
    vehicle: str
    command: str
    result: str

    def text(self) -> str:
        return f"{self.vehicle}: {self.command} {self.result}"


@dataclass(frozen=True)
class TelemetryFallback(Event):
    """A vehicle refused SET_MESSAGE_INTERVAL; its autopilot's fallback request was sent."""

    vehicle: str

    def text(self) -> str:
        return f"{self.vehicle}: SET_MESSAGE_INTERVAL refused, using its fallback stream request"


@dataclass(frozen=True)
class WaitingForPositions(Event):
    """Some vehicles have no position estimate yet (every 5 s)."""

    vehicles: tuple[str, ...]

    def text(self) -> str:
        return f"waiting for a position estimate from {len(self.vehicles)} vehicle(s): " + (
            ", ".join(self.vehicles[:8])
        )


@dataclass(frozen=True)
class OriginFromVehicles(Event):
    """The show has no origin: it was taken from the vehicles' placement (heading 0)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def text(self) -> str:
        return (
            "the show has no origin: using the vehicles' own placement (origin "
            f"{self.lat_deg:.7f}, {self.lon_deg:.7f}, {self.alt_m:.1f} m, heading 0)"
        )


@dataclass(frozen=True)
class DroneAssignment:
    """One row of :class:`Assigned`: show drone (1-based), its vehicle and autopilot."""

    drone: int
    network: int
    sysid: int
    vehicle: str
    autopilot: str


@dataclass(frozen=True)
class Assigned(Event):
    """Every show drone has a vehicle."""

    drones: tuple[DroneAssignment, ...]

    def text(self) -> str:
        rows = [f"drone {a.drone} -> {a.vehicle} ({a.autopilot})" for a in self.drones[:12]]
        return "assignment: " + ", ".join(rows) + (" ..." if len(self.drones) > 12 else "")


@dataclass(frozen=True)
class Refused(Event):
    """Fly refused to arm (or to go on before arming); ``checks`` names the failed checks."""

    level: ClassVar[int] = logging.DEBUG
    checks: tuple[str, ...]
    reason: str

    def text(self) -> str:
        return f"refused ({', '.join(self.checks)}): {self.reason}"


@dataclass(frozen=True)
class TakeoffWaves(Event):
    """Start slots closer than ``radius_m`` climb in different waves."""

    waves: int
    radius_m: float

    def text(self) -> str:
        return f"takeoff in {self.waves} waves (start slots closer than {self.radius_m:g} m)"


@dataclass(frozen=True)
class PhaseCounts(Event):
    """How many vehicles are in each phase (every 3 s during the takeoff)."""

    level: ClassVar[int] = logging.DEBUG
    counts: tuple[tuple[str, int], ...]

    def text(self) -> str:
        return "progress: " + ", ".join(f"{c} {n}" for n, c in self.counts)


@dataclass(frozen=True)
class VehicleLost(Event):
    """No position for ``age_s`` (> lost_s): commanded to land, avoided as an obstacle."""

    level: ClassVar[int] = logging.WARNING
    drone: int
    vehicle: str
    age_s: float
    stage: str

    def text(self) -> str:
        return (
            f"drone {self.drone} ({self.vehicle}): no position for {self.age_s:.1f} s during "
            f"{self.stage}: lost, commanding it to land; avoiding its predicted position"
        )


@dataclass(frozen=True)
class ModeLost(Event):
    """A vehicle left the show's mode mid-show (an RC/GCS override or its own failsafe): fly no
    longer commands it and avoids it as an obstacle."""

    level: ClassVar[int] = logging.WARNING
    drone: int
    vehicle: str
    mode: str
    t_s: float

    def text(self) -> str:
        return (
            f"drone {self.drone} ({self.vehicle}): left the show's mode for {self.mode} at show "
            f"time {self.t_s:.1f} s; no longer commanded, avoided as an obstacle"
        )


@dataclass(frozen=True)
class StartReached(Event):
    """The takeoff is over: ``ready`` of ``total`` vehicles hold their start positions."""

    ready: int
    total: int

    def text(self) -> str:
        return f"{self.ready} of {self.total} vehicles hold their start positions"


@dataclass(frozen=True)
class StartNotSettled(Event):
    """Vehicles still farther than ``tolerance_m`` from their start positions after
    ``timeout_s`` of settling; the show starts with them, as they are within ``allowance_m``
    (``errors_m``: each one's distance, m)."""

    level: ClassVar[int] = logging.WARNING
    drones: tuple[int, ...]
    errors_m: tuple[float, ...]
    tolerance_m: float
    allowance_m: float
    timeout_s: float

    def text(self) -> str:
        pairs = zip(self.drones, self.errors_m, strict=True)
        off = ", ".join(f"drone {d} {e:.2f} m" for d, e in pairs)
        return (f"not settled within {self.tolerance_m:g} m of the start after "
                f"{self.timeout_s:g} s: {off}; starting (within {self.allowance_m:g} m)")


@dataclass(frozen=True)
class ShowStarted(Event):
    """The show clock started."""

    duration_s: float
    rate_hz: float

    def text(self) -> str:
        return f"show started: {self.duration_s:g} s at {self.rate_hz:g} Hz"


@dataclass(frozen=True)
class RtlSwitched(Event):
    """Every vehicle echoed the return height of a new window (``showctl.flight.failsafe``:
    per-formation heights), ``took_s`` after the window's start."""

    window: int
    start_s: float
    took_s: float
    vehicles: int

    def text(self) -> str:
        return (f"return heights of window {self.window} (t = {self.start_s:.1f} s) set on "
                f"{self.vehicles} vehicles in {self.took_s:.2f} s")


@dataclass(frozen=True)
class RtlSwitchLate(Event):
    """A switch of return heights outlasted what the link-loss forecast allowed: a loss now
    may find these vehicles at their old heights (fly keeps re-sending)."""

    level: ClassVar[int] = logging.WARNING
    window: int
    vehicles: tuple[str, ...]
    allowed_s: float

    def text(self) -> str:
        return (f"return heights of window {self.window} not confirmed within "
                f"{self.allowed_s:g} s by " + ", ".join(self.vehicles))


@dataclass(frozen=True)
class GeofenceBreach(Event):
    """Drones outside the polygon or above the ceiling; ``action`` is the show's policy."""

    level: ClassVar[int] = logging.WARNING
    drones: tuple[int, ...]
    action: str

    def text(self) -> str:
        names = ", ".join(f"drone {d}" for d in self.drones)
        what = "landing all" if self.action == "land-all" else "landing it"
        return f"geofence breach by {names}: {what}"


@dataclass(frozen=True)
class AbortRequested(Event):
    """Ctrl-C / SIGTERM: level 1 holds then lands, level 2 lands at once."""

    level: ClassVar[int] = logging.WARNING
    presses: int
    stage: str

    def text(self) -> str:
        how = "all vehicles hold, then land" if self.presses == 1 else "landing now"
        return f"abort during {self.stage}: {how}"


@dataclass(frozen=True)
class SecondAbort(Event):
    """A further Ctrl-C during the hold: land at once."""

    level: ClassVar[int] = logging.WARNING

    def text(self) -> str:
        return "second Ctrl-C: landing now"


@dataclass(frozen=True)
class LandingProgress(Event):
    """Landing: how many are still armed (every 5 s)."""

    still_armed: int

    def text(self) -> str:
        return f"landing: {self.still_armed} still armed"


@dataclass(frozen=True)
class AllDisarmed(Event):
    """Every reachable vehicle is disarmed; ``lost_armed`` were lost while armed."""

    lost_armed: tuple[str, ...] = ()

    def text(self) -> str:
        if self.lost_armed:
            return "all reachable vehicles disarmed; lost, last seen armed: " + ", ".join(
                self.lost_armed
            )
        return "all vehicles disarmed"


@dataclass(frozen=True)
class FlightFailed(Event):
    """An error in flight: every vehicle is landed."""

    level: ClassVar[int] = logging.ERROR
    reason: str

    def text(self) -> str:
        return f"error: {self.reason}; landing everything"


# --- link security and link failures (issue 15) -------------------------------------------------
@dataclass(frozen=True)
class UnsignedLink(Event):
    """No ``--signing-key``: the links are not authenticated (said before anything is sent)."""

    level: ClassVar[int] = logging.WARNING
    networks: tuple[str, ...]

    def text(self) -> str:
        return (
            "MAVLink signing is off on " + ", ".join(self.networks) + ": anyone who can send "
            "packets to these ports can steer the show or fake a vehicle; fly with "
            "--signing-key HEX (the vehicles' MAVLink 2 key; see docs/flying.md, Security)"
        )


@dataclass(frozen=True)
class ForeignSystemIgnored(Event):
    """A system that is not a vehicle of the show (or gives no position) is ignored."""

    level: ClassVar[int] = logging.WARNING
    vehicle: str
    address: str
    reason: str

    def text(self) -> str:
        return f"{self.vehicle} at {self.address}: {self.reason}; ignored"


@dataclass(frozen=True)
class UnexpectedSystemUsed(Event):
    """Fewer of the show's expected sysids were heard than drones need: this one fills in."""

    level: ClassVar[int] = logging.WARNING
    vehicle: str
    address: str

    def text(self) -> str:
        return (
            f"{self.vehicle} at {self.address} is not one of the show's expected sysids; "
            "used because too few expected vehicles answered"
        )


@dataclass(frozen=True)
class DuplicateSysid(Event):
    """One sysid heard from two (or more) live addresses: refused, nothing armed."""

    level: ClassVar[int] = logging.WARNING
    vehicle: str
    addresses: tuple[str, ...]

    def text(self) -> str:
        return f"{self.vehicle} is heard from {' and '.join(self.addresses)}: two systems share it"


@dataclass(frozen=True)
class AddressMoved(Event):
    """A vehicle's pinned address moved (authenticated traffic from the same sysid)."""

    level: ClassVar[int] = logging.WARNING
    vehicle: str
    old: str
    new: str

    def text(self) -> str:
        return f"{self.vehicle}: its address moved from {self.old} to {self.new}"


@dataclass(frozen=True)
class LinkClosed(Event):
    """A TCP connection closed or failed: its vehicle goes stale, then lost; fly reconnects."""

    level: ClassVar[int] = logging.WARNING
    vehicle: str
    endpoint: str
    reason: str

    def text(self) -> str:
        return (
            f"{self.vehicle} ({self.endpoint}): {self.reason}; reconnecting with backoff, the "
            "others fly on"
        )


@dataclass(frozen=True)
class LinkReopened(Event):
    """A closed TCP connection is connected again."""

    level: ClassVar[int] = logging.WARNING
    endpoint: str

    def text(self) -> str:
        return f"{self.endpoint}: reconnected"


@dataclass(frozen=True)
class LandingTimeout(Event):
    """Landing did not finish in time: these vehicles were still armed (a report finding)."""

    level: ClassVar[int] = logging.ERROR
    timeout_s: float
    vehicles: tuple[str, ...]

    def text(self) -> str:
        return (
            f"still armed after {self.timeout_s:g} s of landing: " + ", ".join(self.vehicles)
        )


@dataclass(frozen=True)
class GateChecked(Event):
    """Fly's preflight gate passed: the fleet's limits and response simulated, what the operator
    ignored and what the barrier's guarantee superseded (check ids)."""

    level: ClassVar[int] = logging.INFO
    lag_s: float
    latency_s: float
    limits: str
    ignored: tuple[str, ...]
    superseded: tuple[str, ...]

    def text(self) -> str:
        out = (
            f"preflight passed with the fleet's limits ({self.limits}), lag {self.lag_s:.3g} s, "
            f"latency {self.latency_s:.3g} s"
        )
        if self.superseded:
            out += "; superseded by the barrier's guarantee: " + ", ".join(self.superseded)
        if self.ignored:
            out += "; IGNORED by the operator: " + ", ".join(self.ignored)
        return out


@dataclass(frozen=True)
class FlightStatus(Event):
    """The flight at a glance, every ``STATUS_EVERY_S`` of the loop while the vehicles fly (for
    the live display and ``fly --view``; not kept in the report's events).

    Distances and positions are show frame ENU, m, lifted by ``altitude_m``; drones 1-based.

    Attributes
    ----------
    stage
        The fleet's stage (``takeoff``, ``show``, ``hold``, ``land``).
    t_s, duration_s
        Show time (0 before the show starts) and the show's duration, s.
    phases
        ``(phase, count)`` of every phase some vehicle is in.
    min_distance_m, min_pair
        The closest pair of airborne vehicles with a fresh position now (None: fewer than two).
    worst_min_distance_m, worst_min_distance_t_s, worst_pair
        The closest such pair so far in the flight, and when (show time, s; None when it was
        before the show started).
    threshold_m
        ``safety.min_distance_m``.
    tracking_error_m, worst_tracking_error_m
        The largest distance of a drone flying the show from its reference, now and so far
        (relative to the formation's mean offset when not anchored); None before the show.
    stale, lost
        Vehicles whose position is older than ``stale_s`` / that are lost.
    battery_pct, battery_drone
        The lowest battery (percent) and its drone (None: unknown).
    loop_period_ms, loop_period_max_ms
        Mean and largest loop period since the last status, ms (None: no tick yet).
    messages_lost, messages_received
        Link counters so far (sequence gaps of authenticated traffic; all messages heard).
    pos_enu_m
        ``(N, 3)`` positions as flown (the freshest telemetry; NaN where unknown).
    rgb
        ``(N, 3)`` LED colours sent (0..255), or None before the show sends any.
    """

    level: ClassVar[int] = logging.DEBUG
    stage: str
    t_s: float
    duration_s: float
    phases: tuple[tuple[str, int], ...]
    min_distance_m: float | None
    min_pair: tuple[int, int] | None
    worst_min_distance_m: float | None
    worst_min_distance_t_s: float | None
    worst_pair: tuple[int, int] | None
    threshold_m: float
    tracking_error_m: float | None
    worst_tracking_error_m: float | None
    stale: int
    lost: int
    battery_pct: float | None
    battery_drone: int | None
    loop_period_ms: float | None
    loop_period_max_ms: float | None
    messages_lost: int
    messages_received: int
    pos_enu_m: tuple[tuple[float, float, float], ...]
    rgb: tuple[tuple[int, int, int], ...] | None

    def text(self) -> str:
        md = "-" if self.min_distance_m is None else f"{self.min_distance_m:.2f} m"
        return (
            f"{self.stage} t = {self.t_s:.1f} / {self.duration_s:g} s, min distance {md}, "
            f"stale {self.stale}, lost {self.lost}"
        )
