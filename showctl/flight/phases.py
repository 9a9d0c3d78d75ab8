"""The flight as data: per-vehicle phases, fleet stages and their pure transition functions.

Nothing here touches a socket or a clock. :func:`step` maps one vehicle's phase and what the
ground station observes of it (:class:`Observation`) to its next phase and the :class:`Action`
flags the orchestrator (:mod:`showctl.flight.sequence`) carries out; :func:`next_stage` does the
same for the whole fleet (takeoff, show, hold, land). Retry intervals are the orchestrator's: an
action returned on every tick is sent at most once per its interval.

Per vehicle::

    PENDING --wave open, mode/stream ready--> ARMING --armed--> TAKEOFF (by command)
                                                            \\-> CLIMB (offboard confirmed)
    TAKEOFF --at height--> CLIMB --at start slot, slow--> READY --show starts--> SHOW
    any airborne phase --lost (no position for lost_s)--> LOST (commanded to land once a second)
    SHOW --geofence breach--> LANDING
    SHOW --left the offboard mode (RC/GCS override, its own failsafe)--> MODE_LOST (never
        commanded again: whoever switched it flies it; kept as an obstacle)
    (land stage) --landing mode seen--> LANDING --disarmed--> DOWN
    (land stage) armed on the ground (before the climb, or touched down in the landing mode)
        --> disarm commanded (once a second) until it is disarmed

Fleet: ``TAKEOFF -> SHOW -> HOLD -> LAND -> DONE``. The first abort (Ctrl-C, SIGTERM) in takeoff or
show holds for ``hold_s`` and lands; a second one, or a land-all geofence breach, lands at once.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

from showctl.link.autopilots.base import ArmingProfile, TakeoffStyle


class Phase(enum.IntEnum):
    """Per-vehicle phase (the integer is the ``phase`` column of the fly log)."""

    PENDING = 0
    """On the ground, its takeoff wave not yet started (or the mode/stream not yet ready)."""
    ARMING = 1
    """Arm requested, waiting for the HEARTBEAT to show it armed (and offboard)."""
    TAKEOFF = 2
    """Climbing on its own after NAV_TAKEOFF."""
    CLIMB = 3
    """Steered by setpoints to its start position."""
    READY = 4
    """Holding its start position."""
    SHOW = 5
    """Flying the show."""
    LANDING = 6
    """Commanded to land (or seen landing)."""
    DOWN = 7
    """Disarmed after flying."""
    LOST = 8
    """No position for ``lost_s``: commanded to land, kept as an obstacle."""
    MODE_LOST = 9
    """Left the show's mode mid-show (PX4 OFFBOARD, ArduCopter GUIDED): an RC or ground-station
    override or its own failsafe flies it now, so fly never commands it again (no setpoint, mode,
    land or disarm: fighting an operator's override is worse than losing a drone from the show);
    its telemetry is still read and the others avoid it as an obstacle."""


AIRBORNE = frozenset({Phase.TAKEOFF, Phase.CLIMB, Phase.READY, Phase.SHOW})
"""Phases that ``land`` turns into LANDING."""


class Stage(enum.Enum):
    """What the whole fleet is doing."""

    TAKEOFF = "takeoff"
    SHOW = "show"
    HOLD = "hold"
    LAND = "land"
    DONE = "done"


class Action(enum.Flag):
    """What the orchestrator does for a vehicle on this tick (combinable flags)."""

    NONE = 0
    SET_OFFBOARD = enum.auto()
    """Ask for the offboard/guided mode (autopilot's :meth:`enter_offboard`)."""
    ARM = enum.auto()
    TAKEOFF = enum.auto()
    """Send the takeoff command (autopilots that take off by command)."""
    STREAM_ZERO = enum.auto()
    """A zero-velocity setpoint (the stream some autopilots need before the mode switch)."""
    STEER_START = enum.auto()
    """A velocity setpoint towards the start position."""
    FLY = enum.auto()
    """The show's setpoint (the vehicle takes part in consensus)."""
    HOLD = enum.auto()
    """A fresh zero setpoint: stop here (stale in the show, abort hold, before landing)."""
    LAND = enum.auto()
    """Land (or RTL per the show's landing policy)."""
    DISARM = enum.auto()


class Observation(NamedTuple):
    """What the ground station knows of one vehicle on one tick (s, m).

    An immutable named tuple rather than a frozen dataclass: the orchestrator builds one per
    vehicle per tick, and a tuple is built several times faster (0.4 ms instead of 3 ms per tick
    for 300 vehicles).

    Attributes
    ----------
    stage
        The fleet's :class:`Stage`.
    profile
        The vehicle's autopilot :class:`ArmingProfile`.
    wave_open
        Its takeoff wave may start.
    armed, offboard, landing_mode
        From the last HEARTBEAT: armed; in the mode that follows setpoints; landing or returning.
    on_ground
        EXTENDED_SYS_STATE says it is on the ground.
    position_age_s
        Seconds since its last position.
    stale_s, lost_s
        Age beyond which the position is stale (hold, out of consensus) / the vehicle is lost.
    stream_s
        How long setpoints have been streamed to it while on the ground, s (0: none).
    height_agl_m
        Height above where it stood before arming, m.
    takeoff_height_reached
        Within 0.5 m of its start height (the end of a commanded takeoff).
    at_start
        Within the start tolerance of its start position and slower than 0.5 m/s.
    off_start
        More than twice the start tolerance away from its start position.
    geofence_breach
        Outside the geofence polygon or above its ceiling (checked in the show only).
    """

    stage: Stage
    profile: ArmingProfile
    wave_open: bool = True
    armed: bool = False
    offboard: bool = False
    landing_mode: bool = False
    on_ground: bool = True
    position_age_s: float = 0.0
    stale_s: float = 0.5
    lost_s: float = 3.0
    stream_s: float = 0.0
    height_agl_m: float = 0.0
    takeoff_height_reached: bool = False
    at_start: bool = False
    off_start: bool = False
    geofence_breach: bool = False

    @property
    def stale(self) -> bool:
        return self.position_age_s > self.stale_s

    @property
    def lost(self) -> bool:
        return self.position_age_s > self.lost_s


TAKEOFF_RESEND_BELOW_M = 0.3
"""A commanded takeoff is repeated while the vehicle is still lower than this, m."""


def step(phase: Phase, obs: Observation) -> tuple[Phase, Action]:
    """One vehicle's next phase and the actions of this tick (pure; see the module docstring)."""
    if obs.stage is Stage.TAKEOFF:
        return _takeoff(phase, obs)
    if obs.stage is Stage.SHOW:
        return _show(phase, obs)
    if obs.stage is Stage.HOLD:
        return _hold(phase, obs)
    if obs.stage is Stage.LAND:
        return _land(phase, obs)
    return phase, Action.NONE


def _lost(phase: Phase, obs: Observation) -> bool:
    """Newly lost: armed phases only (a vehicle on the ground is not flying anywhere)."""
    return obs.lost and phase not in (Phase.PENDING, Phase.LOST, Phase.DOWN)


def _takeoff(phase: Phase, obs: Observation) -> tuple[Phase, Action]:
    p = obs.profile
    if _lost(phase, obs):
        return Phase.LOST, Action.LAND
    if phase is Phase.LOST:
        return phase, Action.LAND
    needs_stream = p.stream_before_mode_s > 0
    if phase is Phase.PENDING:
        if not obs.wave_open:
            return phase, Action.NONE
        if p.mode_before_arming and not obs.offboard:
            return phase, Action.SET_OFFBOARD
        if needs_stream and obs.stream_s < p.stream_before_mode_s:
            return phase, Action.STREAM_ZERO
        phase = Phase.ARMING  # and arm on this very tick
    if phase is Phase.ARMING:
        zero = Action.STREAM_ZERO if needs_stream else Action.NONE
        if not obs.armed:
            return phase, Action.ARM | zero
        if p.takeoff is TakeoffStyle.COMMAND:
            phase = Phase.TAKEOFF
        elif obs.offboard:
            phase = Phase.CLIMB
        else:
            return phase, Action.SET_OFFBOARD | zero
    if phase is Phase.TAKEOFF:
        if obs.takeoff_height_reached:
            phase = Phase.CLIMB
        else:
            resend = obs.height_agl_m < TAKEOFF_RESEND_BELOW_M
            return phase, Action.TAKEOFF if resend else Action.NONE
    if phase is Phase.CLIMB:
        return (Phase.READY if obs.at_start else phase), Action.STEER_START
    if phase is Phase.READY:
        return (Phase.CLIMB if obs.off_start else phase), Action.STEER_START
    return phase, Action.NONE


def _show(phase: Phase, obs: Observation) -> tuple[Phase, Action]:
    if phase is Phase.READY:
        phase = Phase.SHOW
    if _lost(phase, obs):
        return Phase.LOST, Action.LAND
    if phase is Phase.LOST:
        return phase, Action.LAND
    if phase is Phase.SHOW and not obs.offboard:
        return Phase.MODE_LOST, Action.NONE
    if phase is Phase.SHOW:
        if obs.geofence_breach and not obs.stale:
            return Phase.LANDING, Action.LAND
        return phase, Action.HOLD if obs.stale else Action.FLY
    if phase is Phase.LANDING and not obs.landing_mode:
        return phase, Action.LAND
    return phase, Action.NONE


def _hold(phase: Phase, obs: Observation) -> tuple[Phase, Action]:
    if phase is Phase.LOST:
        return phase, Action.LAND
    if obs.armed and phase not in (Phase.LANDING, Phase.DOWN, Phase.MODE_LOST):
        return phase, Action.HOLD
    return phase, Action.NONE


def _land(phase: Phase, obs: Observation) -> tuple[Phase, Action]:
    if phase is Phase.MODE_LOST:
        return phase, Action.NONE
    if not obs.armed:
        return (phase if phase is Phase.PENDING else Phase.DOWN), Action.NONE
    on_ground = phase in (Phase.PENDING, Phase.ARMING) or (
        obs.on_ground and phase not in (Phase.SHOW, Phase.LANDING, Phase.LOST, Phase.CLIMB)
    )
    if obs.landing_mode:  # touched down (land detector) but still armed: disarm it
        act = Action.DISARM if obs.on_ground else Action.NONE
        return (phase if phase is Phase.LOST else Phase.LANDING), act
    if on_ground:
        return phase, Action.DISARM
    if phase is Phase.LOST:
        return phase, Action.LAND
    # keep a fresh stream until the HEARTBEAT shows the landing mode: never left in
    # OFFBOARD/GUIDED on a stale setpoint
    return (Phase.LANDING if phase in AIRBORNE else phase), Action.LAND | Action.HOLD


@dataclass(frozen=True)
class FleetObservation:
    """What the orchestrator knows of the whole flight on one tick.

    Attributes
    ----------
    abort_level
        Ctrl-C / SIGTERM count so far.
    abort_level_at_hold
        The count when the hold began (a further one ends the hold).
    stage_elapsed_s
        Seconds since the current stage began.
    hold_s
        How long the hold lasts, s.
    show_t_s, duration_s
        Show clock and the show's duration, s.
    takeoff_done
        Every vehicle is READY or LOST.
    geofence_land_all
        A breach with ``geofence_action: land-all``.
    all_disarmed
        No vehicle that is not lost is armed.
    """

    abort_level: int = 0
    abort_level_at_hold: int = 0
    stage_elapsed_s: float = 0.0
    hold_s: float = 1.0
    show_t_s: float = 0.0
    duration_s: float = 0.0
    takeoff_done: bool = False
    geofence_land_all: bool = False
    all_disarmed: bool = False


def next_stage(stage: Stage, obs: FleetObservation) -> Stage:
    """The fleet's next stage (pure; see the module docstring)."""
    if stage in (Stage.TAKEOFF, Stage.SHOW):
        if obs.abort_level >= 2 or obs.geofence_land_all:
            return Stage.LAND
        if obs.abort_level == 1:
            return Stage.HOLD
        if stage is Stage.TAKEOFF:
            return Stage.SHOW if obs.takeoff_done else stage
        return Stage.HOLD if obs.show_t_s > obs.duration_s else stage
    if stage is Stage.HOLD:
        if obs.abort_level > max(obs.abort_level_at_hold, 1):
            return Stage.LAND  # second Ctrl-C: land now
        return Stage.LAND if obs.stage_elapsed_s >= obs.hold_s else stage
    if stage is Stage.LAND:
        return Stage.DONE if obs.all_disarmed else stage
    return stage
