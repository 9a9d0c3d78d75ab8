"""The fly orchestrator: only I/O. It reads the fleet, drives :mod:`showctl.flight.phases`, and
carries out the actions through the fleet's vehicle-command protocol.

Sequence
--------
1. **Discover** the show's vehicles (:mod:`showctl.flight.discovery`); signing problems are named
   per sysid.
2. **Telemetry**: what the loop needs, per autopilot object.
3. **Frames and assignment** (:mod:`showctl.flight.placement`): each vehicle's local-NED offset
   into the show frame (see :mod:`showctl.link.fleet`); a show without an origin gets one from the
   vehicles; drones take their fixed sysids or the optimal assignment.
4. **Checks**: :func:`showctl.preflight.static_checks` and :func:`showctl.preflight.live_checks`;
   any finding refuses to arm.
5. **Takeoff** in waves, then the **show** clock, then **hold** and **land**: the fleet's
   :class:`~showctl.flight.phases.Stage` and every vehicle's
   :class:`~showctl.flight.phases.Phase` change only through the pure transition functions.

Events are typed (:mod:`showctl.flight.events`) and go through :mod:`logging`; the report is a
:class:`~showctl.flight.report.FlyReport`.
"""

from __future__ import annotations

import contextlib
import gc
import logging
import math
import signal
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.control import FormationController, controller_from_show
from showctl.control.safety import safety_thresholds
from showctl.errors import AbortedError, LinkError, SafetyError, ShowctlError
from showctl.events import Event, emit, event_of
from showctl.flight import events as ev
from showctl.flight import placement
from showctl.flight.commanded import (
    CommandedState,
    FullStateSender,
    VelocityBias,
    response_lags_s,
    trim_times_s,
)
from showctl.flight.discovery import (
    CommandRetry,
    DiscoveryError,
    discover,
    ignore_positionless,
    request_telemetry,
    select_positioned,
    unsigned_networks,
    warn_unsigned,
)
from showctl.flight.failsafe import RtlSwitch, apply_failsafe, policy_of, rtl_altitudes_m
from showctl.flight.gate import gate_checks, measured_response, read_fleet_limits
from showctl.flight.logs import StreamingFlyLog
from showctl.flight.outcome import (
    FleetFacts,
    LinkDowntime,
    Outcome,
    VehicleFacts,
    closest_passes,
    judge,
)
from showctl.flight.phases import (
    Action,
    FleetObservation,
    Observation,
    Phase,
    Stage,
    next_stage,
    step,
)
from showctl.flight.report import (
    FlyLog,
    FlyReport,
    LogRow,
    LoopFigures,
    StatusMonitor,
    VehicleRow,
    positions_at_rows,
    predicted_figures,
    track_figures,
)
from showctl.flight.show_loop import (
    TickClock,
    full_state_setpoints,
    show_setpoints,
    steer_setpoints,
)
from showctl.frames import GeoOrigin
from showctl.geometry import points_in_polygon
from showctl.link import messages as msgs
from showctl.link.fleet import Fleet, FleetBackend, Key, LinkNote, StatusText, Vehicle
from showctl.link.params import FleetParams
from showctl.outputs import jsonable
from showctl.preflight import live_checks
from showctl.preflight.live import link_loss_report
from showctl.preflight.report import Finding
from showctl.show.limits import effective_limits
from showctl.show.model import Show
from showctl.sim.backend import Setpoints
from showctl.sim.metrics import compute_metrics
from showctl.sim.plant import VehicleResponse
from showctl.vehicle_status import VehicleStatus

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
_T = TypeVar("_T")

MODE_RETRY_S = 0.5
"""A mode request is repeated at most this often, s."""
TAKEOFF_RETRY_S = 2.0
"""A takeoff command is repeated at most this often while the vehicle is still low, s."""
LAND_RETRY_S = 1.0
"""Land and disarm commands are repeated at most this often, s."""
PROGRESS_EVERY_S = 3.0
LANDING_NOTE_EVERY_S = 5.0
POSITION_NOTE_EVERY_S = 5.0
MAX_SETTLE_SPEED_M_S = 0.25
"""A vehicle holds its start position when slower than this (its velocity corrected by its
estimate's bias), m/s: within ``start_tolerance_m`` the steering asks for at most 0.15 m/s."""
START_TOLERANCE_M = 0.15
"""The show starts when every vehicle is this close to its start position, m. The show's
first row inherits the start error, so it matches what the vehicles hold and the tracking
figures: the fitted ArduCopter flavour holds within a few cm; PX4 SIH, whose estimator walk
(0.22 m/s) leaves a velocity-steered vehicle ``b / 0.8`` = 0.3 m off, holds within about 0.1 m
once that bias is measured and added to the steering (:class:`VelocityBias`); full-state
tracking on both is 0.3-0.45 m at 3 m/s and below 0.2 m while holding."""
SETTLE_TIMEOUT_S = 10.0
"""Once every vehicle is up, it has this long to settle within ``start_tolerance_m``, s ..."""
START_ALLOWANCE_M = 0.6
"""... after which the show starts with those within this (``start_not_settled``, a warning)
and aborts (holds and lands) if any is farther, m."""
SETTLE_DWELL_S = 1.0
"""A vehicle holds its start once it has stayed within the tolerance, slow, this long, s (it
is still closing in when it first crosses the tolerance: 0.12 m low on PX4 without it)."""
TAKEOFF_DONE_BELOW_M = 0.5
"""A commanded takeoff is over within this of the start height, m."""
STATUS_EVERY_S = 0.1
"""A :class:`~showctl.flight.events.FlightStatus` is emitted this often while flying, s."""
FORECAST_MAX_DRONES = 100
"""Fly forecasts a link loss before arming up to this many drones (preflight: any number)."""
LATE_CHECKS = frozenset({"heartbeat", "position"})
"""Live-check findings that say only that a vehicle's message is late (waited on before arming)."""
LATE_SETTLE_S = 5.0
"""How long the last live check before arming waits for late HEARTBEATs and positions, s."""


@dataclass
class FlyConfig:
    """Options of one flight (the CLI's options, plus timeouts tests may shorten).

    Attributes
    ----------
    rate_hz
        Loop rate, Hz.
    setpoint
        ``full-state`` (default: the commanded state of :mod:`showctl.flight.commanded`, type_mask
        3072), ``velocity``, ``acceleration`` or ``velocity+accel`` (3527 / 3135 / 3079).
    yes
        Skip the confirmation prompt.
    log_dir, json_out
        Where to write logs (``.tlog`` are written by the networks) and the JSON report.
    discover_timeout_s, ready_timeout_s, position_timeout_s, land_timeout_s
        Seconds allowed for discovery, for every vehicle to be armed and climbing, for a
        position estimate, and for landing and disarming.
    stale_s, lost_s
        Position age (s) beyond which a vehicle is stale / lost.
    hold_s
        How long all vehicles hold after the first Ctrl-C (and after the show) before landing, s.
    climb_speed_m_s
        Vertical speed of the takeoff climb (capped by the show's effective limits), m/s.
    arm_retry_s
        Arming is retried this often, s.
    command_timeout_s, command_retries
        Acknowledged commands: seconds per attempt and re-sends.
    start_tolerance_m
        A vehicle holds its start position within this, m (see :data:`START_TOLERANCE_M`).
    anchoring
        Anchor the formation to the show's absolute reference (default on for fly, so the
        formation stands where the audience is; None: as the show file says).
    confirm
        Asked ``question -> bool`` before arming unless ``yes``.
    """

    rate_hz: float = 20.0
    setpoint: str = msgs.DEFAULT_SETPOINT
    yes: bool = False
    log_dir: Path | None = None
    json_out: Path | None = None
    discover_timeout_s: float = 20.0
    ready_timeout_s: float = 120.0
    position_timeout_s: float = 90.0
    land_timeout_s: float = 60.0
    stale_s: float = 0.5
    lost_s: float = 3.0
    hold_s: float = 1.0
    climb_speed_m_s: float = 1.5
    arm_retry_s: float = 3.0
    command_timeout_s: float = 1.0
    command_retries: int = 3
    start_tolerance_m: float = START_TOLERANCE_M
    anchoring: bool | None = True
    confirm: Callable[[str], bool] | None = None
    ignore_checks: tuple[str, ...] = ()
    """Preflight check ids whose findings do not refuse to arm (``--ignore-check``)."""


class AbortSignal:
    """Counts Ctrl-C / SIGTERM while installed (1: hold then land; 2: land now)."""

    def __init__(self) -> None:
        self.level = 0
        self._old: dict[int, Any] = {}
        self.on_signal: list[Callable[[], None]] = []
        """Called on every signal before anything else (fly flushes its logs)."""

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.level += 1
        for f in self.on_signal:
            with contextlib.suppress(Exception):
                f()

    @contextlib.contextmanager
    def installed(self) -> Iterator[AbortSignal]:
        """Install the handlers for SIGINT and SIGTERM (main thread only; else no-op)."""
        try:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[int(sig)] = signal.signal(sig, self._handler)
        except ValueError:  # not the main thread: the caller aborts by setting ``level``
            pass
        try:
            yield self
        finally:
            for signum, h in self._old.items():
                signal.signal(signum, h)
            self._old.clear()


def _failsafe_problem(problem: str, failed: Mapping[str, str]) -> str:
    """A vehicle's failsafe disagreement with what failed after the retries (``failed``:
    :meth:`showctl.link.params.FleetParams.failed`), e.g. ``sysid 3: RTL_ALT did not answer
    (wanted 1800) [RTL_ALT: no PARAM_VALUE after 20 PARAM_SET in 11.2 s]``."""
    if not failed:
        return problem
    return problem + " [" + "; ".join(f"{k}: {v}" for k, v in failed.items()) + "]"


class RefusalError(SafetyError):
    """Fly refuses to arm; ``checks`` are the ids of the failed checks."""

    def __init__(self, message: str, checks: Sequence[str]) -> None:
        super().__init__(message)
        self.checks = tuple(checks)


class _Collector(logging.Handler):
    """Keeps every flight event logged while a flight runs."""

    def __init__(self, sink: list[Event]) -> None:
        super().__init__(logging.DEBUG)
        self.sink = sink

    def emit(self, record: logging.LogRecord) -> None:
        e = event_of(record)
        if e is not None and not isinstance(e, ev.FlightStatus):  # periodic: not kept
            self.sink.append(e)


class _Rate:
    """Per-vehicle rate limit of one kind of command."""

    def __init__(self, n: int, every_s: float) -> None:
        self.every_s = every_s
        self.last = np.full(n, -math.inf)

    def due(self, k: int, now: float) -> bool:
        if now - self.last[k] >= self.every_s:
            self.last[k] = now
            return True
        return False


class Flight:
    """One flight of ``show`` over ``fleet``; :meth:`run` does it all.

    Parameters
    ----------
    show
        A loaded show.
    fleet
        An open fleet (:class:`showctl.link.fleet.Fleet` or
        :class:`showctl.link.mavsdk.MavsdkFleet`; closed by the caller).
    config
        :class:`FlyConfig`.
    abort
        An :class:`AbortSignal` (installed by :meth:`run` when in the main thread).
    """

    def __init__(
        self, show: Show, fleet: Fleet, config: FlyConfig, abort: AbortSignal | None = None
    ) -> None:
        self.show = show
        self.fleet = fleet
        self.cfg = config
        self.abort = abort or AbortSignal()
        self.n = int(show.n)
        self.dt = 1.0 / config.rate_hz
        self.keys: list[Key] = []
        self.origin: GeoOrigin | None = show.origin
        self.phase = np.full(self.n, int(Phase.PENDING), dtype=np.int64)
        self.stage = Stage.TAKEOFF
        self.lift = np.array([0.0, 0.0, float(show.altitude_m)])
        self.limits = effective_limits(show)
        self.anchored = bool(config.anchoring)
        self.start_m = placement.start_positions_m(show)
        self.rho_min = float(show.controller.avoidance.rho_min)
        self.events: list[Event] = []
        self.log: FlyLog = (
            FlyLog(self.n)
            if config.log_dir is None
            else StreamingFlyLog(self.n, Path(config.log_dir))
        )
        self.landing_timeout: ev.LandingTimeout | None = None
        """Set when the landing did not finish in time (its vehicles are report findings)."""
        self.backend: FleetBackend | None = None
        """The show's backend (set when the show starts)."""
        self.hold_backend: FleetBackend | None = None
        self.ground_z = np.zeros(self.n)
        self.land_here = np.zeros(self.n, dtype=bool)
        """Drones that land where they are whatever ``safety.landing`` says (geofence)."""
        self.finished = np.zeros(self.n, dtype=bool)
        """Drones that flew the whole show."""
        self.geofence_land_all = False
        self.max_position_age_s = 0.0
        self.show_clock: TickClock | None = None
        self._seen: set[tuple[Key, str]] = set()
        self._refusal_step = "discovery"
        self.verdict_summary = ""
        self.gate_report: dict[str, Any] = {}
        self.rtl_switch: RtlSwitch | None = None
        """Per-formation return heights switched in flight (set before arming when the plan
        has windows)."""
        self.flown_show: Show = show
        """The show as flown: ``limits`` lowered to the fleet's (set by the preflight gate)."""
        self.flown_response: VehicleResponse | None = None
        """The response a barrier show's filter assumes in flight (the fleet's measured one)."""
        self.report: FlyReport | None = None
        self.controller: FormationController | None = None
        self.commanded: CommandedState | None = None
        """The commanded state of ``--setpoint full-state`` (set when the show starts)."""
        self.full_state: FullStateSender | None = None
        self._rates: dict[str, _Rate] = {}
        self.waves = np.zeros(self.n, dtype=np.int64)
        self.n_waves = 0
        self.wave = 0
        self.stream_since = np.full(self.n, math.inf)
        self.steer_bias = VelocityBias(self.n)
        """The vehicles' velocity-estimate bias, measured while they climb and hold."""
        self.settle_deadline = math.inf
        """When the vehicles must have settled on their start positions (clock s)."""
        self.settle_relaxed = False
        """The settle time ran out: the show starts with vehicles within START_ALLOWANCE_M."""
        self.settled_since = np.full(self.n, math.inf)
        """Since when each vehicle has stayed within the start tolerance, slow (clock s)."""
        self.takeoff_deadline = math.inf
        self.last_progress = -math.inf
        self.hold_level = 0
        self.land_deadline = math.inf
        self.last_landing_note = -math.inf
        self.stage_since = 0.0
        self.status_monitor: StatusMonitor | None = None
        """Builds the periodic FlightStatus (set when the flight starts)."""
        self.next_status_s = -math.inf
        self.last_rgb: FloatArray | None = None
        """The LED colours of the last show tick (None before the show)."""
        self.mode_lost: dict[int, tuple[str, float]] = {}
        """Drone index -> (mode it went to, show time s) for vehicles that left the show's mode."""
        self.links = LinkDowntime(self.n)
        """Link failures and time without link per drone since the flight began."""
        self._links_dirty = False
        fleet.on_text = self._on_text
        fleet.on_refusal = self._on_refusal
        if hasattr(fleet, "link_notes"):
            fleet.on_link = self._on_link
        self.abort.on_signal.append(self._flush_logs)

    # --- events -------------------------------------------------------------------------------
    def _emit(self, event: Event) -> None:
        emit(ev.LOGGER, event)

    @contextlib.contextmanager
    def _collecting(self) -> Iterator[None]:
        handler = _Collector(self.events)
        old = ev.LOGGER.level
        ev.LOGGER.setLevel(logging.DEBUG)
        ev.LOGGER.addHandler(handler)
        try:
            yield
        finally:
            ev.LOGGER.removeHandler(handler)
            ev.LOGGER.setLevel(old)

    def _on_text(self, v: Vehicle, st: StatusText) -> None:
        key = (v.key, st.text)
        if key in self._seen:
            return
        self._seen.add(key)
        if st.severity <= mav.MAV_SEVERITY_WARNING or v.autopilot.is_prearm_message(st.text):
            self._emit(ev.VehicleText(v.name(), int(st.severity), st.text))

    def _on_link(self, note: LinkNote) -> None:
        self._links_dirty = True  # the links' states are read on the next tick
        if note.kind == "moved":
            self._emit(ev.AddressMoved(note.who, note.old, note.new))
        elif note.kind == "closed":
            self._emit(ev.LinkClosed(note.who, note.old, note.new))
        else:
            self._emit(ev.LinkReopened(note.old))

    def _flush_logs(self) -> None:
        """Flush the tlogs and the CSV log to the OS (on every signal, and at the end)."""
        flush = getattr(self.fleet, "flush_logs", None)
        if flush is not None:
            flush()
        if isinstance(self.log, StreamingFlyLog):
            self.log.flush()

    def _on_refusal(self, v: Vehicle, command: int, result: int) -> None:
        key = (v.key, f"ack {command} {result}")
        if key in self._seen or command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return  # interval refusals are handled by the telemetry fallback
        self._seen.add(key)
        self._emit(
            ev.CommandRefused(v.name(), msgs.command_name(command), msgs.result_text(result))
        )

    # --- helpers ------------------------------------------------------------------------------
    def _vehicle(self, k: int) -> Vehicle:
        return self.fleet.vehicles[self.keys[k]]

    def _sleep_until(self, t: float) -> None:
        """Poll the fleet until clock time ``t`` (short waits keep each batch of packets small,
        so the next tick starts on time)."""
        while True:
            left = t - self.fleet.clock()
            if left <= 0.0005:
                return
            self.fleet.poll(min(left, 0.005))

    def _while_polling(self, fn: Callable[[], _T]) -> _T:
        """``fn()`` in a worker thread while this one keeps the fleet polled (telemetry read,
        HEARTBEATs sent): the pre-arm simulations take seconds (minutes on a loaded machine),
        and an unpolled fleet goes stale. ``fn`` must not touch the fleet."""
        box: dict[str, Any] = {}

        def run() -> None:
            try:
                box["value"] = fn()
            except BaseException as exc:  # handed to the caller's thread
                box["error"] = exc

        worker = threading.Thread(target=run, name="showctl-pre-arm", daemon=True)
        worker.start()
        while worker.is_alive():
            self.fleet.poll(0.02)
            if self.abort.level:
                raise AbortedError("aborted during the preflight checks; nothing was armed")
        worker.join()
        if "error" in box:
            raise box["error"]
        value: _T = box["value"]
        return value

    def _retry(self) -> CommandRetry:
        return CommandRetry(self.cfg.command_timeout_s, self.cfg.command_retries)

    # --- before arming ------------------------------------------------------------------------
    def _wait_positions(self, keys: Sequence[Key], need_local: bool) -> list[Key]:
        """Wait (up to ``position_timeout_s``) until every expected vehicle has a global (and
        local) position (unexpected candidates are never awaited: see
        :func:`~showctl.flight.discovery.select_positioned`); returns the vehicles to use. On
        timeout the live checks give the reasons."""
        fleet, cfg = self.fleet, self.cfg
        deadline = fleet.clock() + cfg.position_timeout_s
        last_note = -math.inf
        next_offsets = -math.inf
        while True:
            fleet.poll(0.05)
            if self.origin is not None and fleet.clock() >= next_offsets:
                fleet.update_offsets(self.origin)
                next_offsets = fleet.clock() + 0.5
            chosen, awaited = select_positioned(fleet, self.show, keys, need_local=need_local)
            waiting = [fleet.vehicles[k] for k in awaited]
            if not waiting:
                ignore_positionless(fleet, keys, chosen)
                return chosen
            if self.abort.level:
                raise AbortedError("aborted while waiting for positions; nothing was armed")
            now = fleet.clock()
            if now > deadline:
                self._refuse_from_live_checks(keys)
                names = ", ".join(f"{v.name()} (GPS fix {v.gps_fix_type})" for v in waiting[:10])
                raise RefusalError(
                    f"refusing to arm: no position estimate within {cfg.position_timeout_s:g} s "
                    f"from {names}",
                    ("position",),
                )
            if now - last_note > POSITION_NOTE_EVERY_S:
                last_note = now
                self._emit(ev.WaitingForPositions(tuple(v.name() for v in waiting)))

    def _assign(self, heard: Sequence[Key]) -> list[Key]:
        """Map show drones to vehicles (fixed sysid or optimal assignment)."""
        fleet, show = self.fleet, self.show
        if self.origin is None:
            geo = np.array([fleet.geodetic(k) for k in heard], dtype=np.float64)
            self.origin = placement.origin_from_vehicles(show, heard, geo)
            o = self.origin
            self._emit(ev.OriginFromVehicles(o.lat_deg, o.lon_deg, o.alt_m))
            fleet.poll(0.0)
        origin = self.origin
        xy = np.full((len(heard), 2), np.nan)
        for r, k in enumerate(heard):
            g = fleet.geodetic(k)
            if g is not None:
                xy[r] = np.asarray(origin.geodetic_to_show(*g), dtype=np.float64)[:2]
        slots = np.asarray(show.initial_enu_m, dtype=np.float64)[:, :2]
        expected = placement.is_expected(show, heard)
        asg = placement.assign_vehicles(heard, xy, slots, placement.fixed_keys(show), expected)
        if (asg.vehicle_of_drone < 0).any():
            got = int((asg.vehicle_of_drone >= 0).sum())
            raise RefusalError(
                f"only {got} of {self.n} drones have a vehicle; nothing was armed",
                ("vehicle_missing",),
            )
        keys = [heard[i] for i in asg.vehicle_of_drone.tolist()]
        self._emit(
            ev.Assigned(
                tuple(
                    ev.DroneAssignment(
                        i + 1,
                        k[0],
                        k[1],
                        fleet.vehicles[k].name(),
                        fleet.vehicles[k].autopilot.name,
                    )
                    for i, k in enumerate(keys)
                )
            )
        )
        return keys

    def statuses(self) -> list[VehicleStatus]:
        """Snapshots of the assigned vehicles in drone order."""
        return [self.fleet.status(k, self.origin) for k in self.keys]

    def _live_findings(self, keys: Sequence[Key]) -> list[Finding]:
        statuses = [self.fleet.status(k, self.origin) for k in keys]
        if len(keys) == self.n and self.keys:
            return live_checks(self.show, statuses, np.arange(self.n))
        # before the assignment: the slot check means nothing yet
        return [f for f in live_checks(self.show, statuses, None) if f.check != "slot"]

    def _refuse_from_live_checks(self, keys: Sequence[Key], settle_s: float = 0.0) -> None:
        """Raise :class:`RefusalError` with the live checks' findings for ``keys``, if any.

        With ``settle_s`` > 0, findings that only say a message is late (a HEARTBEAT or a
        position older than its bound) are waited on for up to ``settle_s`` s of fleet time
        while the fleet is polled: on a lossy link a live vehicle's HEARTBEATs are lost in runs
        (three 1 Hz ones at 20 % loss for one vehicle in 125 every second), and it is heard
        again within a second or two; a silent vehicle is still refused after the wait."""
        findings = self._live_findings(keys)
        end = self.fleet.clock() + settle_s
        while (findings and all(f.check in LATE_CHECKS for f in findings)
               and self.fleet.clock() < end):
            self.fleet.poll(0.05)
            findings = self._live_findings(keys)
        if findings:
            raise RefusalError(
                "refusing to arm: " + "; ".join(f.message for f in findings[:20]),
                tuple(dict.fromkeys(f.check for f in findings)),
            )

    def _checks(self) -> None:
        """The whole preflight (:mod:`showctl.flight.gate`: static, plan, the closed loop with
        the fleet's limits and measured latency) and the live checks; any finding not ignored
        refuses to arm."""
        params = FleetParams(self.fleet)
        limits = response = None
        with params:
            if params.available:
                limits = read_fleet_limits(params, self.keys)
                response = measured_response(params, self.keys, self.dt, self.show)
        gate = self._while_polling(lambda: gate_checks(
            self.show, limits=limits, response=response, ignore=self.cfg.ignore_checks,
            setpoint=self.cfg.setpoint,  # full-state: the model takes the lag out of the loop
        ))
        self.flown_show = gate.show
        av = self.show.controller.avoidance
        self.flown_response = response if av.method == "barrier" and av.enabled else None
        self.gate_report = jsonable({
            "preflight": {
                "fleet_limits": limits,
                "limits_simulated": gate.show.limits,
                "response": response,
                "sim": gate.figures.get("sim"),
                "ignored": [f.as_dict() for f in gate.ignored],
                "superseded": [f.as_dict() for f in gate.warnings],
            }
        })
        if not gate.passed:
            raise RefusalError(
                "refusing to arm: the show fails its preflight: "
                + "; ".join(f.message for f in gate.blocking[:10]),
                tuple(dict.fromkeys(f.check for f in gate.blocking)),
            )
        self._set_failsafe(params, response)
        end = self.fleet.clock() + 0.5  # fresh states after the simulations (the fleet waited)
        while self.fleet.clock() < end:
            self.fleet.poll(0.02)
        self._refuse_from_live_checks(self.keys, settle_s=LATE_SETTLE_S)
        lim = gate.show.limits
        self._emit(
            ev.GateChecked(
                0.0 if response is None else response.lag_s,
                0.0 if response is None else response.latency_s,
                f"{lim.max_horizontal_speed_m_s:g} m/s, {lim.max_horizontal_accel_m_s2:g} m/s^2",
                tuple(dict.fromkeys(f.check for f in gate.ignored)),
                tuple(dict.fromkeys(f.check for f in gate.warnings)),
            )
        )

    def _set_failsafe(self, params: FleetParams, response: VehicleResponse | None) -> None:
        """Set every vehicle's own link-loss failsafe to ``safety.link_loss`` (PARAM_SET, read
        back) and forecast a total loss of the ground station; a vehicle whose parameters do
        not read back as set refuses to arm."""
        policy = policy_of(self.show)
        info: dict[str, Any] = {"policy": policy}
        self.gate_report["link_loss"] = info
        vehicles = [self._vehicle(k) for k in range(self.n)]
        plan = None
        if self.n <= FORECAST_MAX_DRONES:  # preflight's link_loss check
            flavor = vehicles[0].autopilot.name if vehicles else "px4"
            # the flight the gate simulates: full-state takes the lag and latency out of the
            # law's loop (the ideal plant, so the heights are preflight's whatever the link's
            # latency); the other modes fly through them (docs/flying.md, the forecast)
            flown = None if self.cfg.setpoint == msgs.FULL_STATE else response
            rep = self._while_polling(
                lambda: link_loss_report(self.show, autopilot=flavor, response=flown))
            plan = rep.forecast.rtl
            info["flight"] = "ideal (as the gate)" if flown is None else "measured response"
            info["forecast"] = rep.figures()
            if plan is not None:
                info["windows"] = plan.rows()
                info["switch_s"] = plan.switch_s
            found = rep.finding()
            if found is not None:
                info["finding"] = found.as_dict()
                if "link_loss" not in self.cfg.ignore_checks:
                    raise RefusalError("refusing to arm: " + found.message, ("link_loss",))
        if not params.available:
            info["set"] = False
            info["why"] = "this backend has no MAVLink parameter protocol"
            return
        t_set = self.fleet.clock()
        with params:
            checks = apply_failsafe(
                params,
                self.keys,
                [v.autopilot.name for v in vehicles],
                [v.name() for v in vehicles],
                policy,
                plan if plan is not None else rtl_altitudes_m(self.start_m[:, 2], policy).tolist(),
            )
        info["set"] = True
        if plan is not None and plan.windows:  # the later windows' heights go out in flight
            info["switches"] = []
            self.rtl_switch = RtlSwitch(plan, params, self.keys,
                                        [v.autopilot.name for v in vehicles],
                                        [v.name() for v in vehicles], info["switches"])
        info["set_s"] = self.fleet.clock() - t_set  # types read, set, read back (fleet clock)
        info["vehicles"] = [
            {"vehicle": c.vehicle, "wanted": c.wanted, "read_back": c.read_back, "ok": c.ok,
             "failed": params.failed(key)}  # {parameter: what failed after the retries}
            for c, key in zip(checks, self.keys, strict=True)
        ]
        bad = [(c, key) for c, key in zip(checks, self.keys, strict=True) if not c.ok]
        if bad:
            raise RefusalError(
                "refusing to arm: the link-loss failsafe did not read back as set: "
                + "; ".join(_failsafe_problem(c.problem(), params.failed(key))
                            for c, key in bad[:10]),
                ("failsafe",),
            )

    def _prepare(self) -> FormationController:
        """Everything before arming: discovery, telemetry, assignment, checks, confirmation."""
        cfg = self.cfg
        self._refusal_step = "discovery"
        warn_unsigned(self.fleet)
        heard = discover(
            self.fleet,
            self.show,
            timeout_s=cfg.discover_timeout_s,
            abort_level=lambda: self.abort.level,
        )
        self._refusal_step = "telemetry"
        request_telemetry(self.fleet, heard, cfg.rate_hz, self._retry())
        self._refusal_step = "position"
        heard = self._wait_positions(heard, need_local=False)
        self._refusal_step = "vehicle_missing"
        self.keys = self._assign(heard)
        self._refusal_step = "position"
        self._wait_positions(self.keys, need_local=True)
        controller = controller_from_show(self.show, cfg.anchoring, dt_s=self.dt)
        self.anchored = bool(np.any(np.asarray(controller.params.pin) > 0))
        self._refusal_step = "checks"
        self._checks()
        if self.flown_show is not self.show or self.flown_response is not None:
            # fly what the gate simulated: the fleet's limits, the measured response (barrier)
            controller = controller_from_show(
                self.flown_show, cfg.anchoring, dt_s=self.dt, response=self.flown_response
            )
            self.limits = effective_limits(self.flown_show)
        if not cfg.yes:
            self._refusal_step = "confirmation"
            question = f"arm {self.n} vehicles and fly '{self.show.name}'?"
            if cfg.confirm is None or not cfg.confirm(question):
                raise AbortedError("not confirmed; nothing was armed")
        return controller

    # --- observations -----------------------------------------------------------------------
    def _observations(
        self,
        stage: Stage,
        pos: FloatArray,
        vel: FloatArray,
        age: FloatArray,
        *,
        wave_open: BoolArray | None = None,
        stream_s: FloatArray | None = None,
        breach: BoolArray | None = None,
        now: float | None = None,
    ) -> list[Observation]:
        cfg = self.cfg
        dist = np.linalg.norm(pos - self.start_m, axis=1)
        speed = np.linalg.norm(vel, axis=1)
        tol = START_ALLOWANCE_M if self.settle_relaxed else cfg.start_tolerance_m
        inside = (dist < tol) & (speed < MAX_SETTLE_SPEED_M_S)
        if now is not None:  # the takeoff: inside for SETTLE_DWELL_S
            self.settled_since = np.where(inside, np.minimum(self.settled_since, now), math.inf)
            inside = now - self.settled_since >= SETTLE_DWELL_S
        at_start = inside.tolist()
        off_start = (dist > 2 * tol).tolist()
        reached = (pos[:, 2] >= self.start_m[:, 2] - TAKEOFF_DONE_BELOW_M).tolist()
        agl = np.nan_to_num(pos[:, 2] - self.ground_z, nan=0.0).tolist()
        ages = age.tolist()
        waves = [True] * self.n if wave_open is None else wave_open.tolist()
        streams = [0.0] * self.n if stream_s is None else stream_s.tolist()
        breaches = [False] * self.n if breach is None else breach.tolist()
        vehicles = [self.fleet.vehicles[key] for key in self.keys]
        stale_s, lost_s = cfg.stale_s, cfg.lost_s
        on_ground = mav.MAV_LANDED_STATE_ON_GROUND
        out = []
        for k, v in enumerate(vehicles):
            ap = v.autopilot
            mode = v.custom_mode
            out.append(
                Observation(
                    stage,
                    ap.profile,
                    waves[k],
                    v.armed,
                    ap.is_offboard(mode),
                    ap.is_landing(mode),
                    v.landed_state == on_ground,
                    ages[k],
                    stale_s,
                    lost_s,
                    streams[k],
                    agl[k],
                    reached[k],
                    at_start[k],
                    off_start[k],
                    breaches[k],
                )
            )
        return out

    def _step_all(self, obs: list[Observation], stage_name: str) -> list[Action]:
        """Apply :func:`step` to every vehicle; emits VehicleLost on the way."""
        actions = []
        phases = [Phase(p) for p in self.phase.tolist()]
        for k, o in enumerate(obs):
            before = phases[k]
            after, act = step(before, o)
            if after is not before:
                self.phase[k] = int(after)
                if after is Phase.LOST:
                    self._emit(
                        ev.VehicleLost(k + 1, self._vehicle(k).name(), o.position_age_s, stage_name)
                    )
            if after is Phase.MODE_LOST and before is not Phase.MODE_LOST:
                self._mode_lost(k)
            actions.append(act)
        return actions

    def _mode_lost(self, k: int) -> None:
        v = self._vehicle(k)
        t = 0.0 if self.show_clock is None else self.fleet.clock() - self.show_clock.start_s
        mode = v.autopilot.mode_name(v.custom_mode)
        self.mode_lost[k] = (mode, t)
        self._emit(ev.ModeLost(k + 1, v.name(), mode, t))

    def _update_links(self, now: float) -> None:
        """Read every drone's link state after a link note (gaps without link, per drone)."""
        self._links_dirty = False
        link_up = getattr(self.fleet, "link_up", None)
        if link_up is not None and self.keys:
            self.links.update(now, [bool(link_up(key)) for key in self.keys])

    def _command(self, k: int, act: Action, now: float) -> None:
        """Carry out the command actions of vehicle ``k`` (rate-limited per kind)."""
        key = self.keys[k]
        fleet = self.fleet
        if Action.SET_OFFBOARD in act and self._rates["mode"].due(k, now):
            fleet.enter_offboard(key)
        if Action.ARM in act and self._rates["arm"].due(k, now):
            fleet.arm(key)
        if Action.TAKEOFF in act and self._rates["takeoff"].due(k, now):
            fleet.takeoff(key, float(self.start_m[k, 2] - self.ground_z[k]))
        if Action.LAND in act and self._rates["land"].due(k, now):
            rtl = self.show.safety.landing == "rtl" and not bool(self.land_here[k])
            fleet.land(key, rtl=rtl)
        if Action.DISARM in act and self._rates["disarm"].due(k, now):
            fleet.disarm(key)

    @staticmethod
    def _mask(actions: list[Action], flag: Action) -> BoolArray:
        return np.array([flag in a for a in actions], dtype=bool)

    # --- stages -------------------------------------------------------------------------------
    def _begin_flight(self) -> None:
        cfg = self.cfg
        assert self.origin is not None
        self.hold_backend = FleetBackend(
            self.fleet, self.keys, self.origin.heading_deg, kind="velocity", stale_s=cfg.stale_s
        )
        self._rates = {
            "mode": _Rate(self.n, MODE_RETRY_S),
            "arm": _Rate(self.n, cfg.arm_retry_s),
            "takeoff": _Rate(self.n, TAKEOFF_RETRY_S),
            "land": _Rate(self.n, LAND_RETRY_S),
            "disarm": _Rate(self.n, LAND_RETRY_S),
        }
        self.links.start(
            [int(getattr(self._vehicle(k), "link_failures", 0)) for k in range(self.n)]
        )
        self._links_dirty = True
        self.status_monitor = StatusMonitor(
            threshold_m=float(self.show.safety.min_distance_m),
            duration_s=float(self.show.duration_s),
            stale_s=cfg.stale_s,
            anchored=self.anchored,
        )

    def _begin_takeoff(self, now: float) -> None:
        assert self.hold_backend is not None
        pos0, _ = self.hold_backend.states()
        self.ground_z = np.nan_to_num(pos0[:, 2].copy())
        radius = 2.0 * self.rho_min
        self.waves = placement.takeoff_waves(self.start_m[:, :2], radius)
        self.n_waves = int(self.waves.max()) + 1 if self.n else 0
        if self.n_waves > 1:
            self._emit(ev.TakeoffWaves(self.n_waves, radius))
        self.fleet.freeze_offsets(self.keys)
        self.wave = 0
        self.stream_since = np.full(self.n, math.inf)
        self.takeoff_deadline = now + self.cfg.ready_timeout_s
        self.last_progress = -math.inf
        self.steer_bias = VelocityBias(self.n)
        self.settle_deadline = math.inf
        self.settle_relaxed = False

    def _takeoff_tick(self, now: float) -> None:
        cfg = self.cfg
        assert self.hold_backend is not None
        phase = self.phase
        if now > self.takeoff_deadline and (phase < Phase.CLIMB).any():
            waiting = [
                f"{self._vehicle(int(k)).name()} ({Phase(int(phase[k])).name.lower()})"
                for k in np.flatnonzero(phase < Phase.CLIMB)[:10]
            ]
            raise SafetyError(f"not ready within {cfg.ready_timeout_s:g} s: " + ", ".join(waiting))
        pos, vel = self.hold_backend.states()
        age = self.hold_backend.age_s
        up = (phase == Phase.CLIMB) | (phase == Phase.READY)
        bias = self.steer_bias.update(pos, vel, now - age, up & (age <= cfg.stale_s))
        self._settle_bound(now, pos)
        # wave gating: a wave may start when every earlier-wave drone is above nav altitude
        in_wave = self.waves == self.wave
        if self.wave < self.n_waves and (phase[in_wave] >= Phase.CLIMB).all():
            floor = min(
                float(self.show.safety.min_nav_altitude_m), 0.8 * float(self.show.altitude_m)
            )
            if ((pos[in_wave, 2] - self.ground_z[in_wave]) >= floor).all():
                self.wave += 1
        stream_s = np.where(np.isfinite(self.stream_since), now - self.stream_since, 0.0)
        obs = self._observations(
            Stage.TAKEOFF, pos, vel - bias, age, wave_open=self.waves <= self.wave,
            stream_s=stream_s, now=now,
        )
        actions = self._step_all(obs, "takeoff")
        if (self.phase == Phase.LOST).all():
            raise LinkError("lost telemetry from every vehicle during takeoff")
        for k, act in enumerate(actions):
            self._command(k, act, now)
        zero = self._mask(actions, Action.STREAM_ZERO)
        self.stream_since[zero & ~np.isfinite(self.stream_since)] = now
        steer = self._mask(actions, Action.STEER_START)
        lim = self.limits
        sp = steer_setpoints(
            pos,
            self.start_m,
            self.ground_z,
            self.phase == Phase.CLIMB,
            climb_speed_m_s=min(cfg.climb_speed_m_s, lim.climb_speed_m_s),
            max_horizontal_speed_m_s=lim.max_horizontal_speed_m_s,
            min_nav_altitude_m=float(self.show.safety.min_nav_altitude_m),
            bias_m_s=np.where(steer[:, None], bias, 0.0),
        )
        sp.vel_enu_m_s[zero] = 0.0
        self.hold_backend.enabled = zero | steer
        self.hold_backend.send(sp)
        if now - self.last_progress > PROGRESS_EVERY_S and not self._takeoff_done():
            self.last_progress = now
            counts = tuple(
                (p.name.lower(), int((self.phase == p).sum()))
                for p in Phase
                if (self.phase == p).any()
            )
            self._emit(ev.PhaseCounts(counts))

    def _settle_bound(self, now: float, pos: FloatArray) -> None:
        """The bounded wait for the start positions: :data:`SETTLE_TIMEOUT_S` from when every
        vehicle is up (climbing to or holding its start); then the show starts with the ones
        within :data:`START_ALLOWANCE_M` (a ``start_not_settled`` warning), and a vehicle
        farther than that aborts the flight (hold, land)."""
        phase = self.phase
        alive = phase != Phase.LOST
        if not math.isfinite(self.settle_deadline):
            if alive.any() and (phase[alive] >= Phase.CLIMB).all():
                self.settle_deadline = now + SETTLE_TIMEOUT_S
            return
        if self.settle_relaxed or now < self.settle_deadline or self._takeoff_done():
            return
        waiting = np.flatnonzero(alive & (phase != Phase.READY))
        dist = np.linalg.norm(pos - self.start_m, axis=1)
        far = [int(k) for k in waiting if not dist[k] < START_ALLOWANCE_M]
        if far:
            raise SafetyError(
                f"not at the start position within {SETTLE_TIMEOUT_S:g} s: "
                + ", ".join(f"{self._vehicle(k).name()} {dist[k]:.2f} m off" for k in far[:10])
            )
        self.settle_relaxed = True
        self._emit(ev.StartNotSettled(
            tuple(int(k) + 1 for k in waiting), tuple(round(float(dist[k]), 3) for k in waiting),
            float(self.cfg.start_tolerance_m), START_ALLOWANCE_M, SETTLE_TIMEOUT_S))

    def _takeoff_done(self) -> bool:
        return bool(np.isin(self.phase, (Phase.READY, Phase.LOST)).all())

    def _begin_show(self, now: float, controller: FormationController) -> None:
        assert self.origin is not None
        self._emit(ev.StartReached(int((self.phase == Phase.READY).sum()), self.n))
        self.backend = FleetBackend(
            self.fleet,
            self.keys,
            self.origin.heading_deg,
            kind=self.cfg.setpoint if self.cfg.setpoint in msgs.SETPOINT_KINDS else "velocity",
            stale_s=self.cfg.stale_s,
        )
        if self.cfg.setpoint == msgs.FULL_STATE:
            aps = [self._vehicle(k).autopilot for k in range(self.n)]
            self.commanded = CommandedState(
                self.n,
                controller.params.limits,
                response_lags_s(aps),
                self.dt,
                barrier=controller.params.barrier,
                trim_tau_s=trim_times_s(aps),
            )
            self.full_state = FullStateSender(self.fleet, self.keys, self.origin.heading_deg)
        self.controller = controller
        self.show_clock = TickClock(self.dt, now)
        if self.rtl_switch is not None:
            self.rtl_switch.start()
        self.max_position_age_s = 0.0
        self._emit(ev.ShowStarted(float(self.show.duration_s), self.cfg.rate_hz))

    def _geofence(self, pos: FloatArray, check: BoolArray) -> BoolArray:
        """``(N,)`` drones of ``check`` outside the polygon or above the ceiling."""
        gf = self.show.safety.geofence
        out = np.zeros(self.n, dtype=bool)
        if gf is None:
            return out
        if gf.polygon_enu_m is not None:
            out |= ~points_in_polygon(pos[:, :2], np.asarray(gf.polygon_enu_m, dtype=np.float64))
        if gf.ceiling_m is not None:
            out |= pos[:, 2] > float(gf.ceiling_m)
        return out & check

    def _show_tick(self, now: float) -> None:
        assert self.backend is not None and self.show_clock is not None
        t = now - self.show_clock.start_s
        self.fleet.poll(0.0)
        pos, vel = self.backend.states()
        age = self.backend.age_s
        stale = age > self.cfg.stale_s
        breach = self._geofence(pos, ~stale & (self.phase == Phase.SHOW))
        if breach.any():
            drones = tuple(int(k) + 1 for k in np.flatnonzero(breach))
            action = str(self.show.safety.geofence_action)
            if action == "land-all":
                self._emit(ev.GeofenceBreach(drones, action))
                self.geofence_land_all = True
                breach[:] = False
            else:
                for d in drones:
                    self._emit(ev.GeofenceBreach((d,), action))
                self.land_here |= breach
        obs = self._observations(Stage.SHOW, pos, vel, age, breach=breach)
        actions = self._step_all(obs, "show")
        for k, act in enumerate(actions):
            if act & (Action.LAND | Action.DISARM):
                self._command(k, act, now)
        fly = self._mask(actions, Action.FLY)
        hold = self._mask(actions, Action.HOLD)
        assert self.controller is not None
        self.backend.enabled = fly | hold
        cmd_pos: FloatArray | None = None
        if self.commanded is not None and self.full_state is not None:
            fs = full_state_setpoints(
                self.commanded,
                self.controller,
                self.show,
                t,
                pos,
                vel,
                age,
                self.dt,
                lift_m=self.lift,
                active=fly,
                stale=hold,
            )
            self.full_state.send(fs, self.backend.enabled)
            if fs.rgb is not None:
                self.backend.send_leds(np.asarray(fs.rgb))
            sp = Setpoints(fs.accel_enu_m_s2, fs.cmd_vel_enu_m_s, fs.rgb)
            cmd_pos = fs.cmd_pos_enu_m
        else:
            sp = show_setpoints(
                self.controller,
                self.show,
                t,
                pos,
                vel,
                self.dt,
                lift_m=self.lift,
                active=fly,
                stale=hold,
            )
            self.backend.send(sp)
        self._log(t, sp, pos, vel, age, cmd_pos)
        if self.rtl_switch is not None:
            for event in self.rtl_switch.tick(t, now):
                assert isinstance(event, Event)
                self._emit(event)
        live = self.phase == Phase.SHOW
        if live.any():
            self.max_position_age_s = max(self.max_position_age_s, float(age[live].max()))

    def _log(
        self, t: float, sp: Setpoints, pos: FloatArray, vel: FloatArray, age: FloatArray,
        cmd_pos: FloatArray | None = None,
    ) -> None:
        h = np.asarray(self.show.reference.h(t), dtype=np.float64) + self.lift
        rgb = (
            np.asarray(sp.rgb, dtype=np.float64)
            if sp.rgb is not None
            else np.full((self.n, 3), np.nan)
        )
        self.last_rgb = rgb if sp.rgb is not None else None
        self.log.append(
            LogRow(t, sp.vel_enu_m_s, sp.accel_enu_m_s2, pos, vel, h, age, self.phase.copy(), rgb,
                   cmd_pos)
        )

    def _status_tick(self, now: float, clock: TickClock) -> None:
        """Emit :class:`~showctl.flight.events.FlightStatus` every :data:`STATUS_EVERY_S`
        (positions as flown, show frame, lifted; the live display and ``fly --view``)."""
        backend = self.backend if self.stage is Stage.SHOW else self.hold_backend
        if now < self.next_status_s or self.status_monitor is None or backend is None:
            return
        late = now - self.next_status_s > STATUS_EVERY_S
        self.next_status_s = (now if late else self.next_status_s) + STATUS_EVERY_S
        pos, _ = backend.states()
        t, ref = 0.0, None
        if self.show_clock is not None:
            t = min(max(now - self.show_clock.start_s, 0.0), float(self.show.duration_s))
        if self.stage is Stage.SHOW:
            ref = np.asarray(self.show.reference.h(t), dtype=np.float64) + self.lift
        battery = np.array(
            [getattr(self._vehicle(k), "battery_pct", None) for k in range(self.n)], dtype=float
        )
        self._emit(
            self.status_monitor.update(
                stage=self.stage.value,
                t_s=t,
                phase=self.phase,
                pos_m=pos,
                ref_m=ref,
                age_s=backend.age_s,
                battery_pct=battery,
                periods_s=clock.periods_s,
                messages_lost=self.fleet.messages_lost(),
                messages_received=self.fleet.messages_received(),
                rgb=self.last_rgb,
            )
        )

    def _hold_tick(self, now: float) -> None:
        assert self.hold_backend is not None
        self.fleet.poll(0.0)
        pos, vel = self.hold_backend.states()
        obs = self._observations(Stage.HOLD, pos, vel, self.hold_backend.age_s)
        actions = self._step_all(obs, "hold")
        for k, act in enumerate(actions):
            self._command(k, act, now)
        self.hold_backend.enabled = self._mask(actions, Action.HOLD)
        self.hold_backend.hold()

    def _land_tick(self, now: float) -> None:
        assert self.hold_backend is not None
        self.fleet.poll(0.0)
        pos, vel = self.hold_backend.states()
        obs = self._observations(Stage.LAND, pos, vel, self.hold_backend.age_s)
        actions = self._step_all(obs, "landing")
        for k, act in enumerate(actions):
            self._command(k, act, now)
        hold = self._mask(actions, Action.HOLD)
        self.hold_backend.enabled = hold
        if hold.any():
            self.hold_backend.hold()
        if self._all_disarmed():
            return
        armed = np.array([self._vehicle(k).armed for k in range(self.n)])
        if now > self.land_deadline:  # a finding of the report (failed to land), not an error
            names = tuple(self._vehicle(int(k)).name() for k in np.flatnonzero(armed))
            self.landing_timeout = ev.LandingTimeout(self.cfg.land_timeout_s, names)
            self._emit(self.landing_timeout)
            return
        if now - self.last_landing_note > LANDING_NOTE_EVERY_S:
            self.last_landing_note = now
            self._emit(ev.LandingProgress(int(armed.sum())))

    def _all_disarmed(self) -> bool:
        armed = np.array([self._vehicle(k).armed for k in range(self.n)], dtype=bool)
        lost = self.phase == Phase.LOST
        return not bool((armed & ~lost).any())

    def _enter(self, old: Stage, new: Stage, now: float, controller: FormationController) -> None:
        """Side effects of a stage change (events, clocks)."""
        if old is Stage.SHOW or (old is Stage.TAKEOFF and new is not Stage.SHOW):
            self.finished = self.phase == Phase.SHOW
        if new is Stage.SHOW:
            self._begin_show(now, controller)
        elif new in (Stage.HOLD, Stage.LAND) and old in (Stage.TAKEOFF, Stage.SHOW):
            if self.abort.level:
                self._emit(ev.AbortRequested(min(self.abort.level, 2), old.value))
        elif old is Stage.HOLD and new is Stage.LAND and self.abort.level > max(self.hold_level, 1):
            self._emit(ev.SecondAbort())
        if new is Stage.HOLD:
            self.hold_level = self.abort.level
        if new is Stage.LAND:
            self.land_deadline = now + self.cfg.land_timeout_s
            self.last_landing_note = -math.inf
        if new is Stage.DONE:
            lost_armed = tuple(
                self._vehicle(k).name()
                for k in range(self.n)
                if self._vehicle(k).armed and self.phase[k] == Phase.LOST
            )
            self._emit(ev.AllDisarmed(lost_armed))
        self.stage = new
        self.stage_since = now

    def _fleet_observation(self, now: float) -> FleetObservation:
        t = 0.0 if self.show_clock is None else now - self.show_clock.start_s
        return FleetObservation(
            abort_level=self.abort.level,
            abort_level_at_hold=self.hold_level,
            stage_elapsed_s=now - self.stage_since,
            hold_s=self.cfg.hold_s,
            show_t_s=t,
            duration_s=float(self.show.duration_s),
            takeoff_done=self._takeoff_done(),
            geofence_land_all=self.geofence_land_all,
            all_disarmed=self._all_disarmed(),
        )

    def _fly(self, controller: FormationController) -> ShowctlError | None:
        """Takeoff, show, hold, land; returns the error that cut the flight short, if any.

        The cyclic garbage collector is paused during the flight (collected just before): the
        loop allocates no reference cycles, and a full collection in the middle of a tick would
        be a latency spike for every vehicle.
        """
        fleet = self.fleet
        self._begin_flight()
        now = fleet.clock()
        self._begin_takeoff(now)
        self.stage, self.stage_since = Stage.TAKEOFF, now
        self.hold_level = 0
        failure: ShowctlError | None = None
        tick = TickClock(self.dt, now)
        gc.collect()
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            while self.stage is not Stage.DONE and self.landing_timeout is None:
                now = fleet.clock()
                if self._links_dirty:
                    self._update_links(now)
                new = next_stage(self.stage, self._fleet_observation(now))
                if new is not self.stage:
                    self._enter(self.stage, new, now, controller)
                    tick = TickClock(self.dt, now)
                    if new is Stage.DONE:
                        break
                clock = self.show_clock if self.stage is Stage.SHOW else tick
                assert clock is not None
                clock.tick(now)
                try:
                    if self.stage is Stage.TAKEOFF:
                        self._takeoff_tick(now)
                    elif self.stage is Stage.SHOW:
                        self._show_tick(now)
                    elif self.stage is Stage.HOLD:
                        self._hold_tick(now)
                    else:
                        self._land_tick(now)
                except ShowctlError as exc:
                    failure = exc
                    if self.stage is Stage.LAND:  # keep landing the others until the timeout
                        self._emit(ev.FlightFailed(str(exc)))
                        self._sleep_until(clock.done(now, fleet.clock()))
                        continue
                    self._emit(ev.FlightFailed(str(exc)))
                    new = Stage.LAND if self.abort.level >= 2 else Stage.HOLD
                    self._enter(self.stage, new, fleet.clock(), controller)
                    tick = TickClock(self.dt, fleet.clock())
                    continue
                due = clock.done(now, fleet.clock())
                self._status_tick(fleet.clock(), clock)  # in the tick's slack, not its work
                self._sleep_until(due)
        finally:
            if was_enabled:
                gc.enable()
        return failure

    # --- the whole thing ----------------------------------------------------------------------
    def run(self) -> FlyReport:
        """Discover, check, arm, take off, fly, land; returns the report (also written on
        refusal, failure and abort, and raised as the matching error)."""
        with self.abort.installed(), self._collecting():
            return self._run()

    def _run(self) -> FlyReport:
        try:
            controller = self._prepare()
        except ShowctlError as exc:  # refused before arming: nothing flew
            checks = exc.checks if isinstance(exc, RefusalError) else (self._refusal_step,)
            if isinstance(exc, DiscoveryError):
                checks = (exc.check,)
            self._emit(ev.Refused(tuple(checks), str(exc)))
            if isinstance(exc, AbortedError):  # the operator: aborted (130), never "refused"
                self._disarm_grounded()
                facts = FleetFacts(operator_abort=True)
            else:
                facts = FleetFacts(refused=str(exc))
            verdict = judge([], facts, safety_thresholds(self.show))
            rep = FlyReport(verdict.outcome.value, str(self.show.name), self.n, refused=True)
            rep.reasons = list(verdict.reasons)
            rep.ignored_checks = list(self.cfg.ignore_checks)
            rep.extra.update(jsonable(self.gate_report))
            self._finish(rep)
            raise
        failure = self._fly(controller)  # never raises: a landing timeout is a finding
        rep = self._report(failure=failure)
        self._finish(rep)
        if self.abort.level:
            raise AbortedError(f"aborted by the operator: {self._landed_words()}")
        if failure is not None:
            raise failure
        if self.geofence_land_all:
            raise SafetyError(f"geofence breach: the show was stopped; {self._landed_words()}")
        if rep.outcome != Outcome.COMPLETED.value:
            raise SafetyError(self.verdict_summary)
        return rep

    def _disarm_grounded(self) -> None:
        """Aborted before the flight: disarm every heard vehicle that is armed (fly armed none,
        but one may be armed on the ground by someone else), for at most 3 s."""
        fleet = self.fleet
        armed = [k for k, v in fleet.vehicles.items() if v.armed and v.autopilot.supported]
        end = fleet.clock() + 3.0
        while armed and fleet.clock() < end:
            for k in armed:
                fleet.disarm(k)
            again = min(fleet.clock() + LAND_RETRY_S, end)
            while fleet.clock() < again:
                fleet.poll(0.02)
            armed = [k for k in armed if fleet.vehicles[k].armed]

    def link_rows(self) -> list[dict[str, Any]]:
        """Per drone: its vehicle's pinned address and link figures (the report's ``links``)."""
        rows = []
        for i, k in enumerate(self.keys):
            v = self.fleet.vehicles[k]
            addr = getattr(self.fleet, "address_of", None)
            rows.append(
                {
                    "drone": i + 1,
                    "network": k[0],
                    "sysid": k[1],
                    "address": None if addr is None else addr(k),
                    "messages_lost": int(v.lost),
                    "link_failures": int(getattr(v, "link_failures", 0)),
                    "address_moves": int(getattr(v, "address_moves", 0)),
                }
            )
        return rows

    def _landed_words(self) -> str:
        armed = [self._vehicle(k).name() for k in range(self.n) if self._vehicle(k).armed]
        if not armed:
            return "all vehicles landed and disarmed"
        return "still armed (lost): " + ", ".join(armed)

    def _vehicle_facts(self) -> list[VehicleFacts]:
        """What the flight knows of each drone's vehicle, for :func:`judge`."""
        n = self.n
        age_max = np.zeros(n)
        closest = np.full(n, np.inf)
        partner = np.full(n, -1, dtype=np.int64)
        if len(self.log):
            age = self.log.column("position_age_s")
            in_show = self.log.column("phase") == int(Phase.SHOW)
            with np.errstate(invalid="ignore"):
                age_max = np.where(in_show, age, 0.0).max(axis=0)
            pos = positions_at_rows(self.log, self.cfg.stale_s)  # the drones at one instant
            fresh = age <= self.cfg.stale_s
            radius = max(float(self.show.safety.min_distance_m), self.rho_min)
            closest, partner = closest_passes(pos, fresh, radius)
        out = []
        failures = self.links.failures(
            [int(getattr(self.fleet.vehicles[key], "link_failures", 0)) for key in self.keys]
        )
        down_s = self.links.total_s(self.fleet.clock())
        for k, key in enumerate(self.keys):
            v = self.fleet.vehicles[key]
            lost = self.phase[k] == Phase.LOST
            mode_lost = self.mode_lost.get(k)
            out.append(
                VehicleFacts(
                    drone=k + 1,
                    network=key[0],
                    sysid=key[1],
                    finished=bool(self.finished[k]),
                    lost=bool(lost),
                    disarmed=bool(not v.armed and not lost),
                    geofence=bool(self.land_here[k]),
                    max_position_age_s=float(age_max[k]),
                    closest_m=float(closest[k]),
                    closest_to=int(partner[k]) + 1 if partner[k] >= 0 else None,
                    messages_lost=v.messages_lost,  # sequence gaps of authenticated traffic
                    link_failures=int(failures[k]),
                    link_down_s=float(down_s[k]) if failures[k] and down_s[k] > 0 else None,
                    mode_lost_to=None if mode_lost is None else mode_lost[0],
                    mode_lost_t_s=None if mode_lost is None else mode_lost[1],
                )
            )
        return out

    def _report(self, failure: ShowctlError | None = None) -> FlyReport:
        """The report: the judged outcome, figures from telemetry, loop timing, link counters,
        per-vehicle rows."""
        fleet = self.fleet
        clock = self.show_clock
        th = safety_thresholds(self.show)
        facts = FleetFacts(
            operator_abort=bool(self.abort.level),
            failure=None if failure is None or self.abort.level else str(failure),
            geofence_land_all=self.geofence_land_all,
        )
        verdict = judge(self._vehicle_facts(), facts, th)
        self.verdict_summary = verdict.summary()
        rep = FlyReport(
            outcome=verdict.outcome.value,
            vehicle_outcomes=list(verdict.vehicles),
            reasons=list(verdict.reasons),
            ignored_checks=list(self.cfg.ignore_checks),
            thresholds=jsonable(th) | {"stale_limit_s": verdict.stale_limit_s},
            extra=jsonable(dict(self.gate_report)),
            show=str(self.show.name),
            drones=self.n,
            vehicles=[
                VehicleRow(
                    i + 1,
                    k[0],
                    k[1],
                    fleet.vehicles[k].autopilot.name,
                    Phase(int(self.phase[i])).name.lower(),
                )
                for i, k in enumerate(self.keys)
            ],
            loop=LoopFigures.of(
                [] if clock is None else clock.periods_s, [] if clock is None else clock.work_s
            ),
            max_position_age_s=self.max_position_age_s,
            rate_hz=self.cfg.rate_hz,
            anchored=self.anchored,
            messages_received=fleet.messages_received(),
            messages_lost=fleet.messages_lost(),
            messages_sent=fleet.messages_sent(),
        )
        if len(self.log):
            rep.track = track_figures(
                self.log,
                stale_s=self.cfg.stale_s,
                rho_min_m=self.rho_min,
                anchored=self.anchored,
                finished=self.finished,
                dt_s=self.dt,
            )
            ok = self.finished
            if ok.sum() >= 2:
                # the metrics contract over the drones that flew the whole show (a lost or
                # geofenced drone is reported in events and per-vehicle errors instead)
                t = self.log.column("t_s")[:, 0]
                pos = self.log.columns("pos_e_m", "pos_n_m", "pos_u_m")
                ref = self.log.columns("ref_e_m", "ref_n_m", "ref_u_m")
                acc = self.log.columns("cmd_acc_e_m_s2", "cmd_acc_n_m_s2", "cmd_acc_u_m_s2")
                rep.metrics = compute_metrics(
                    t,
                    pos[:, ok] - self.lift,
                    ref[:, ok] - self.lift,
                    rho_min_m=self.rho_min,
                    accel_enu_m_s2=acc[:, ok],
                    formation_tolerance_m=float(self.show.safety.formation_tolerance_m),
                    anchored=self.anchored,
                )
                rep.metrics_drones = [int(i) + 1 for i in np.flatnonzero(ok)]
            rep.setpoint = self.cfg.setpoint
            rep.predicted = predicted_figures(self.show, anchored=self.anchored, dt_s=self.dt)
        return rep

    def _finish(self, rep: FlyReport) -> None:
        rep.events = list(self.events)
        if not rep.refused:
            rep.extra["links"] = self.link_rows()
            rep.extra["signed"] = not unsigned_networks(self.fleet)
        if self.cfg.log_dir is not None:
            self._flush_logs()
            self.log.write(Path(self.cfg.log_dir))
        self.report = rep
        if self.cfg.json_out is not None:
            rep.write_json(Path(self.cfg.json_out))


def fly(show: Show, fleet: Fleet, config: FlyConfig, abort: AbortSignal | None = None) -> FlyReport:
    """Fly ``show`` over ``fleet`` (see the module docstring); returns the report."""
    return Flight(show, fleet, config, abort).run()
