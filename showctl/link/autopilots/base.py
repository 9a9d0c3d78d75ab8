"""The abstract :class:`Autopilot`: what the fly sequence needs to know of a vehicle's firmware.

An autopilot object is stateless behaviour with its tables as class data. It builds the MAVLink
messages of each step (with the pure builders of :mod:`showctl.link.messages`) and reads the
vehicle's answers: always the HEARTBEAT's mode, never a COMMAND_ACK alone (PX4 acknowledges
OFFBOARD with ACCEPTED and then stays in Hold when no setpoint stream runs).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.link import messages as msgs

Message = Any
"""A pymavlink message object (pymavlink ships no type stubs)."""


@dataclass(frozen=True)
class TelemetryRequest:
    """One SET_MESSAGE_INTERVAL request.

    Attributes
    ----------
    message_id
        MAVLink message id.
    rate_hz
        Wanted rate, Hz; 0 switches the message off (interval -1).
    """

    message_id: int
    rate_hz: float


class TakeoffStyle(enum.Enum):
    """How a vehicle leaves the ground."""

    COMMAND = "command"
    """MAV_CMD_NAV_TAKEOFF climbs to the start height (ArduCopter GUIDED)."""
    SETPOINTS = "setpoints"
    """A velocity-setpoint climb in the offboard mode (PX4 OFFBOARD)."""


@dataclass(frozen=True)
class ArmingProfile:
    """The order of the arming steps, as data for :func:`showctl.flight.phases.step`.

    Attributes
    ----------
    mode_before_arming
        Enter the offboard mode while disarmed (ArduCopter GUIDED), else after arming.
    stream_before_mode_s
        Seconds of setpoint stream the autopilot needs before it accepts the offboard mode, s
        (PX4 wants more than 1 s at >= 2 Hz); 0: none.
    takeoff
        :class:`TakeoffStyle`.
    """

    mode_before_arming: bool
    stream_before_mode_s: float
    takeoff: TakeoffStyle


@dataclass(frozen=True)
class LimitParameter:
    """A firmware parameter that bounds the vehicle's motion.

    Attributes
    ----------
    name
        Parameter name (e.g. ``MPC_XY_VEL_MAX``).
    field
        The :class:`VehicleLimits` field it sets.
    scale
        Multiplier to SI units (ArduCopter's cm/s and cm/s^2: 0.01).
    """

    name: str
    field: str
    scale: float = 1.0


@dataclass(frozen=True)
class VehicleLimits:
    """Motion limits read from a vehicle's parameters (None: not reported), SI units."""

    max_horizontal_speed_m_s: float | None = None
    max_vertical_speed_m_s: float | None = None
    max_horizontal_accel_m_s2: float | None = None
    max_vertical_accel_m_s2: float | None = None


class Autopilot(ABC):
    """An autopilot's behaviour (PX4, ArduCopter, or :class:`UnknownAutopilot`).

    Class attributes are the tables; instances carry no state.
    """

    name: ClassVar[str] = "unknown"
    """``"px4"``, ``"ardupilot"`` or ``"unknown"`` (the report's ``autopilot`` value)."""
    supported: ClassVar[bool] = True
    """False: fly refuses the vehicle (no offboard protocol known)."""
    modes: ClassVar[Mapping[int, str]] = {}
    """HEARTBEAT custom_mode -> human-readable name."""
    profile: ClassVar[ArmingProfile] = ArmingProfile(False, 0.0, TakeoffStyle.SETPOINTS)
    supports_led: ClassVar[bool] = False
    """True: LED_CONTROL sets the vehicle's RGB LEDs."""
    unused_streams: ClassVar[tuple[int, ...]] = ()
    """Messages the autopilot streams unasked that fly switches off (cost, not safety)."""
    limit_parameters: ClassVar[tuple[LimitParameter, ...]] = ()
    """Parameters that bound the vehicle's motion (read by :meth:`limits_from_parameters`)."""
    prearm_prefixes: ClassVar[tuple[str, ...]] = ("PreArm", "Arm", "Failsafe")
    """STATUSTEXT prefixes that explain a refused arming or a failsafe."""
    fast_gcs_heartbeat: ClassVar[bool] = False
    """The vehicle gets fly's ground-station HEARTBEAT every
    :data:`showctl.link.fleet.GCS_HEARTBEAT_PERIOD_S` (its GCS failsafe counts only those), not
    at 1 Hz."""
    response_lag_s: ClassVar[float] = 0.3
    """How late the vehicle's position follows a full-state setpoint (position + velocity +
    acceleration, type_mask 3072), s: ``--setpoint full-state`` streams the commanded state
    this far ahead (see :mod:`showctl.flight.commanded`)."""
    position_trim_s: ClassVar[float] = 0.0
    """Integral time of the ground's trim of the streamed position, s (0: none): for a vehicle
    that settles off its full-state setpoint (PX4's velocity-estimate walk leaves it ``b / kp``
    behind); 0 for one whose position loop is too slow for it (ArduCopter)."""

    # --- modes ------------------------------------------------------------------------------
    def mode_name(self, custom_mode: int) -> str:
        """A mode's name, e.g. ``"GUIDED"``; ``"mode N"`` when unknown."""
        return self.modes.get(custom_mode, f"mode {custom_mode}")

    @abstractmethod
    def is_offboard(self, custom_mode: int) -> bool:
        """Whether the vehicle follows our setpoints in this mode."""

    @abstractmethod
    def is_landing(self, custom_mode: int) -> bool:
        """Whether the vehicle lands (or returns) on its own in this mode."""

    # --- commands ---------------------------------------------------------------------------
    @abstractmethod
    def enter_offboard(self, sysid: int) -> list[Message]:
        """Messages that ask for the mode that follows SET_POSITION_TARGET_LOCAL_NED."""

    @abstractmethod
    def takeoff(self, sysid: int, climb_m: float) -> list[Message]:
        """Messages that start a climb of ``climb_m`` (only for :attr:`TakeoffStyle.COMMAND`)."""

    @abstractmethod
    def land(self, sysid: int, *, rtl: bool) -> list[Message]:
        """Messages that land the vehicle where it is, or return it to launch (``rtl``)."""

    def arm(self, sysid: int) -> list[Message]:
        """MAV_CMD_COMPONENT_ARM_DISARM 1 (never forced)."""
        return [msgs.arm(sysid)]

    def disarm(self, sysid: int) -> list[Message]:
        """MAV_CMD_COMPONENT_ARM_DISARM 0 (autopilots refuse it in flight)."""
        return [msgs.disarm(sysid)]

    # --- telemetry --------------------------------------------------------------------------
    def telemetry(self, loop_rate_hz: float) -> list[TelemetryRequest]:
        """What the loop needs at which rate, plus switching off :attr:`unused_streams`."""
        wanted = [
            TelemetryRequest(mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, loop_rate_hz),
            TelemetryRequest(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 2.0),
            TelemetryRequest(mav.MAVLINK_MSG_ID_GPS_RAW_INT, 1.0),
            TelemetryRequest(mav.MAVLINK_MSG_ID_SYS_STATUS, 1.0),
            TelemetryRequest(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0),
            TelemetryRequest(mav.MAVLINK_MSG_ID_HOME_POSITION, 0.5),
        ]
        return wanted + [TelemetryRequest(m, 0.0) for m in self.unused_streams]

    def telemetry_fallback(self, sysid: int, loop_rate_hz: float) -> list[Message]:
        """Messages to send when the vehicle refuses SET_MESSAGE_INTERVAL ([]: none known)."""
        return []

    # --- texts and parameters ---------------------------------------------------------------
    def is_prearm_message(self, text: str) -> bool:
        """Whether a STATUSTEXT explains a refused arming or a failsafe (shown to the operator)."""
        return text.startswith(self.prearm_prefixes)

    def limits_from_parameters(self, values: Mapping[str, float]) -> VehicleLimits:
        """:class:`VehicleLimits` from parameter values (names of :attr:`limit_parameters`)."""
        fields: dict[str, float] = {}
        for p in self.limit_parameters:
            if p.name in values and p.field not in fields:
                fields[p.field] = float(values[p.name]) * p.scale
        return VehicleLimits(**fields)


class UnknownAutopilot(Autopilot):
    """A vehicle whose firmware fly does not know: decoded, never flown."""

    name = "unknown"
    supported = False

    def is_offboard(self, custom_mode: int) -> bool:
        return False

    def is_landing(self, custom_mode: int) -> bool:
        return False

    def enter_offboard(self, sysid: int) -> list[Message]:
        return []

    def takeoff(self, sysid: int, climb_m: float) -> list[Message]:
        return []

    def land(self, sysid: int, *, rtl: bool) -> list[Message]:
        return [msgs.return_to_launch(sysid) if rtl else msgs.land(sysid)]
