"""ArduPilot Copter (4.x): GUIDED control, NAV_TAKEOFF, LAND and RTL modes, LED_CONTROL.

Measured behaviour this class encodes (the recorded ArduCopter 4.7 SITL trace in
``tests/data/traces``): mode numbers (GUIDED 4, RTL 6, LAND 9); it sends almost nothing unasked, so
fly asks with SET_MESSAGE_INTERVAL (REQUEST_DATA_STREAM as a fallback for older firmware); GUIDED is
set before arming; it leaves the ground only with MAV_CMD_NAV_TAKEOFF; its arming refusals come as
``PreArm:``/``Arm:`` STATUSTEXTs; LED_CONTROL sets RGB LEDs (``NTF_LED_OVERRIDE = 1``).
"""

from __future__ import annotations

from typing import ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.link import messages as msgs
from showctl.link.autopilots.base import (
    ArmingProfile,
    Autopilot,
    LimitParameter,
    Message,
    TakeoffStyle,
    TelemetryRequest,
)

DATA_STREAMS: tuple[tuple[int, float], ...] = (
    (mav.MAV_DATA_STREAM_POSITION, 0.0),  # 0: the loop rate
    (mav.MAV_DATA_STREAM_EXTENDED_STATUS, 2.0),
    (mav.MAV_DATA_STREAM_EXTRA3, 1.0),
)
"""REQUEST_DATA_STREAM fallback (stream, rate Hz; 0 = the loop rate)."""

MIN_TAKEOFF_M = 1.0
"""The smallest NAV_TAKEOFF climb fly asks for, m."""


class ArduCopter(Autopilot):
    """ArduPilot Copter (see the module docstring)."""

    name = "ardupilot"
    fast_gcs_heartbeat = True  # FS_GCS_TIMEOUT counts the ground station's HEARTBEATs only
    modes: ClassVar[dict[int, str]] = {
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
    profile = ArmingProfile(
        mode_before_arming=True, stream_before_mode_s=0.0, takeoff=TakeoffStyle.COMMAND
    )
    supports_led = True
    response_lag_s = 0.1
    """ArduCopter 4.7 SITL follows full-state setpoints about 0.1 s late (recorded trace: best
    alignment 0.1 s, 0.27 m mean error shifted)."""
    limit_parameters = (
        LimitParameter("WPNAV_SPEED", "max_horizontal_speed_m_s", 0.01),
        LimitParameter("WPNAV_SPEED_UP", "max_vertical_speed_m_s", 0.01),
        LimitParameter("WPNAV_ACCEL", "max_horizontal_accel_m_s2", 0.01),
        LimitParameter("WPNAV_ACCEL_Z", "max_vertical_accel_m_s2", 0.01),
    )

    def is_offboard(self, custom_mode: int) -> bool:
        return custom_mode == int(mav.COPTER_MODE_GUIDED)

    def is_landing(self, custom_mode: int) -> bool:
        return custom_mode in (int(mav.COPTER_MODE_LAND), int(mav.COPTER_MODE_RTL))

    def enter_offboard(self, sysid: int) -> list[Message]:
        return [msgs.set_mode(sysid, mav.COPTER_MODE_GUIDED)]

    def takeoff(self, sysid: int, climb_m: float) -> list[Message]:
        return [msgs.takeoff(sysid, max(float(climb_m), MIN_TAKEOFF_M))]

    def land(self, sysid: int, *, rtl: bool) -> list[Message]:
        return [msgs.set_mode(sysid, mav.COPTER_MODE_RTL if rtl else mav.COPTER_MODE_LAND)]

    def telemetry(self, loop_rate_hz: float) -> list[TelemetryRequest]:
        base = super().telemetry(loop_rate_hz)
        return base + [TelemetryRequest(mav.MAVLINK_MSG_ID_BATTERY_STATUS, 1.0)]

    def telemetry_fallback(self, sysid: int, loop_rate_hz: float) -> list[Message]:
        out = []
        for stream, rate in DATA_STREAMS:
            hz = int(round(loop_rate_hz)) if rate == 0 else int(rate)
            out.append(msgs.request_data_stream(sysid, stream, hz))
        return out
