"""Autopilot strategies: how PX4 and ArduPilot (Copter) differ, as classes with data tables.

Picked from ``HEARTBEAT.autopilot`` by :func:`strategy_for`. The sequences themselves live in
``showctl.fly``; a strategy says *which* messages a step needs and how to read the vehicle's answer
(always the HEARTBEAT's mode, never the COMMAND_ACK alone: PX4 acks OFFBOARD with ACCEPTED and then
stays in Hold when no setpoint stream runs, as the recorded trace shows).

Measured behaviour these tables encode (DESIGN.md, MAVLink notes; ``shared/traces``):

* PX4: ``custom_mode = main << 16 | sub << 24``; OFFBOARD needs a setpoint stream (>= 2 Hz for more
  than 1 s) *before* the switch; it streams its telemetry unasked (about 400 msg/s), so fly switches
  off what it does not use; a takeoff is flown in OFFBOARD by velocity setpoints; NAV_LAND lands.
* ArduCopter: mode numbers (GUIDED 4, RTL 6, LAND 9); it sends almost nothing unasked, so fly asks
  with SET_MESSAGE_INTERVAL (REQUEST_DATA_STREAM as a fallback for older firmware); GUIDED is set
  before arming; it leaves the ground only with MAV_CMD_NAV_TAKEOFF; LED_CONTROL sets RGB LEDs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mav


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


class AutopilotStrategy:
    """Autopilot-specific modes and sequences (a base with the shared behaviour).

    Class attributes are the tables; instances carry no state.
    """

    name: ClassVar[str] = "unknown"
    modes: ClassVar[dict[int, str]] = {}
    """custom_mode -> human-readable name."""
    offboard_mode: ClassVar[tuple[int, int]] = (0, 0)
    """(main, sub) of the mode that follows SET_POSITION_TARGET_LOCAL_NED."""
    land_mode: ClassVar[tuple[int, int]] = (0, 0)
    rtl_mode: ClassVar[tuple[int, int]] = (0, 0)
    takeoff_by_command: ClassVar[bool] = False
    """True: MAV_CMD_NAV_TAKEOFF leaves the ground (ArduCopter); False: a setpoint climb (PX4)."""
    offboard_before_arming: ClassVar[bool] = False
    """True: switch to the offboard mode while disarmed (ArduCopter GUIDED)."""
    stream_before_offboard_s: ClassVar[float] = 0.0
    """Seconds of setpoint stream needed before the offboard switch (PX4 wants > 1 s)."""
    supports_led: ClassVar[bool] = False
    land_by_mode: ClassVar[bool] = True
    """True: land with DO_SET_MODE (ArduCopter LAND); False: MAV_CMD_NAV_LAND (PX4)."""
    unused_streams: ClassVar[tuple[int, ...]] = ()
    """Messages the autopilot streams unasked that fly switches off (cost, not safety)."""

    @staticmethod
    def custom_mode(main: int, sub: int) -> int:
        """The HEARTBEAT ``custom_mode`` value of (main, sub)."""
        return main

    def mode_name(self, custom_mode: int) -> str:
        """A mode's name, e.g. ``"GUIDED"``; ``"mode N"`` when unknown."""
        return self.modes.get(custom_mode, f"mode {custom_mode}")

    def is_mode(self, custom_mode: int, mode: tuple[int, int]) -> bool:
        """Whether the HEARTBEAT's ``custom_mode`` is ``mode`` (main, sub)."""
        return custom_mode == self.custom_mode(*mode)

    def is_offboard(self, custom_mode: int) -> bool:
        """Whether the vehicle follows our setpoints in this mode."""
        return self.is_mode(custom_mode, self.offboard_mode)

    def is_landing(self, custom_mode: int) -> bool:
        """Whether the vehicle is landing (or returning) on its own."""
        return self.is_mode(custom_mode, self.land_mode) or self.is_mode(custom_mode, self.rtl_mode)

    def telemetry(self, loop_rate_hz: float) -> list[TelemetryRequest]:
        """What the loop needs, at which rate (plus switching off :attr:`unused_streams`)."""
        wanted = [
            TelemetryRequest(mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, loop_rate_hz),
            TelemetryRequest(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 2.0),
            TelemetryRequest(mav.MAVLINK_MSG_ID_GPS_RAW_INT, 1.0),
            TelemetryRequest(mav.MAVLINK_MSG_ID_SYS_STATUS, 1.0),
            TelemetryRequest(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0),
            TelemetryRequest(mav.MAVLINK_MSG_ID_HOME_POSITION, 0.5),
        ]
        return wanted + [TelemetryRequest(m, 0.0) for m in self.unused_streams]


# PX4 custom main modes (px4_custom_mode.h) and AUTO sub modes.
PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


class PX4Strategy(AutopilotStrategy):
    """PX4 multicopter (v1.13+): OFFBOARD control, NAV_LAND, no RGB LED message."""

    name = "px4"
    modes = {
        _px4(PX4_MAIN_MANUAL): "MANUAL",
        _px4(PX4_MAIN_ALTCTL): "ALTCTL",
        _px4(PX4_MAIN_POSCTL): "POSCTL",
        _px4(PX4_MAIN_AUTO): "AUTO",
        _px4(PX4_MAIN_AUTO, PX4_AUTO_READY): "AUTO.READY",
        _px4(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF): "AUTO.TAKEOFF",
        _px4(PX4_MAIN_AUTO, PX4_AUTO_LOITER): "AUTO.LOITER",
        _px4(PX4_MAIN_AUTO, PX4_AUTO_MISSION): "AUTO.MISSION",
        _px4(PX4_MAIN_AUTO, PX4_AUTO_RTL): "AUTO.RTL",
        _px4(PX4_MAIN_AUTO, PX4_AUTO_LAND): "AUTO.LAND",
        _px4(PX4_MAIN_ACRO): "ACRO",
        _px4(PX4_MAIN_OFFBOARD): "OFFBOARD",
        _px4(PX4_MAIN_STABILIZED): "STABILIZED",
    }
    offboard_mode = (PX4_MAIN_OFFBOARD, 0)
    land_mode = (PX4_MAIN_AUTO, PX4_AUTO_LAND)
    rtl_mode = (PX4_MAIN_AUTO, PX4_AUTO_RTL)
    takeoff_by_command = False
    offboard_before_arming = False
    stream_before_offboard_s = 1.5
    supports_led = False
    land_by_mode = False
    unused_streams = (
        mav.MAVLINK_MSG_ID_ATTITUDE,
        mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
        mav.MAVLINK_MSG_ID_ATTITUDE_TARGET,
        mav.MAVLINK_MSG_ID_HIGHRES_IMU,
        mav.MAVLINK_MSG_ID_ODOMETRY,
        mav.MAVLINK_MSG_ID_ALTITUDE,
        mav.MAVLINK_MSG_ID_VFR_HUD,
        mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
        mav.MAVLINK_MSG_ID_DISTANCE_SENSOR,
        mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
        mav.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT,
        mav.MAVLINK_MSG_ID_TIMESYNC,
        mav.MAVLINK_MSG_ID_SCALED_PRESSURE,
        mav.MAVLINK_MSG_ID_OPEN_DRONE_ID_LOCATION,
        mav.MAVLINK_MSG_ID_OPEN_DRONE_ID_SYSTEM,
    )

    @staticmethod
    def custom_mode(main: int, sub: int) -> int:
        return _px4(main, sub)

    def mode_name(self, custom_mode: int) -> str:
        name = self.modes.get(custom_mode)
        if name is not None:
            return name
        return f"mode ({(custom_mode >> 16) & 0xFF}, {(custom_mode >> 24) & 0xFF})"


class ArduCopterStrategy(AutopilotStrategy):
    """ArduPilot Copter (4.x): GUIDED control, NAV_TAKEOFF, LAND mode, LED_CONTROL."""

    name = "ardupilot"
    modes = {
        mav.COPTER_MODE_STABILIZE: "STABILIZE",
        mav.COPTER_MODE_ACRO: "ACRO",
        mav.COPTER_MODE_ALT_HOLD: "ALT_HOLD",
        mav.COPTER_MODE_AUTO: "AUTO",
        mav.COPTER_MODE_GUIDED: "GUIDED",
        mav.COPTER_MODE_LOITER: "LOITER",
        mav.COPTER_MODE_RTL: "RTL",
        mav.COPTER_MODE_CIRCLE: "CIRCLE",
        mav.COPTER_MODE_LAND: "LAND",
        mav.COPTER_MODE_POSHOLD: "POSHOLD",
        mav.COPTER_MODE_BRAKE: "BRAKE",
        mav.COPTER_MODE_SMART_RTL: "SMART_RTL",
    }
    offboard_mode = (mav.COPTER_MODE_GUIDED, 0)
    land_mode = (mav.COPTER_MODE_LAND, 0)
    rtl_mode = (mav.COPTER_MODE_RTL, 0)
    takeoff_by_command = True
    offboard_before_arming = True
    stream_before_offboard_s = 0.0
    supports_led = True
    land_by_mode = True
    unused_streams = ()

    def telemetry(self, loop_rate_hz: float) -> list[TelemetryRequest]:
        base = super().telemetry(loop_rate_hz)
        return base + [TelemetryRequest(mav.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0)]


ARDUPILOT_DATA_STREAMS: tuple[tuple[int, int], ...] = (
    (mav.MAV_DATA_STREAM_POSITION, 0),  # rate filled in with the loop rate
    (mav.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
    (mav.MAV_DATA_STREAM_EXTRA3, 1),
)
"""REQUEST_DATA_STREAM fallback for firmware that refuses SET_MESSAGE_INTERVAL (rate 0 = loop)."""


_BY_AUTOPILOT: dict[int, type[AutopilotStrategy]] = {
    mav.MAV_AUTOPILOT_PX4: PX4Strategy,
    mav.MAV_AUTOPILOT_ARDUPILOTMEGA: ArduCopterStrategy,
}

_BY_NAME: dict[str, type[AutopilotStrategy]] = {"px4": PX4Strategy, "ardupilot": ArduCopterStrategy}


def strategy_for(autopilot: int, flavor: str = "auto") -> AutopilotStrategy:
    """The strategy for a HEARTBEAT ``autopilot`` value, or the one ``flavor`` forces.

    Parameters
    ----------
    autopilot
        ``HEARTBEAT.autopilot`` (MAV_AUTOPILOT_PX4 12, MAV_AUTOPILOT_ARDUPILOTMEGA 3).
    flavor
        ``"auto"`` (from ``autopilot``), ``"px4"`` or ``"ardupilot"``.

    Returns
    -------
    AutopilotStrategy
        The base strategy (no offboard support) when ``autopilot`` is unknown and ``flavor`` is
        ``"auto"``; fly refuses such vehicles.
    """
    if flavor != "auto":
        return _BY_NAME[flavor]()
    return _BY_AUTOPILOT.get(autopilot, AutopilotStrategy)()
