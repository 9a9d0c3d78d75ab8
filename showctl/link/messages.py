"""Pure MAVLink message builders: setpoints, commands, telemetry requests and LEDs.

Nothing here touches a socket or a clock. Every builder returns a pymavlink message object of the
explicit ``ardupilotmega`` dialect (a superset of ``common``); the connection packs and sends it.
Show-frame vectors are converted to the vehicle's local NED axes with :mod:`showctl.frames` only.

Frames
------
``SET_POSITION_TARGET_LOCAL_NED`` uses ``MAV_FRAME_LOCAL_NED`` (1): x north, y east, z down, metres
about the vehicle's *own* local origin. Velocities and accelerations are free vectors (rotate only);
positions need the vehicle's offset into the show frame (see :class:`showctl.link.fleet.Fleet`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.frames import show_to_ned

# --- type_mask (POSITION_TARGET_TYPEMASK): a set bit means "ignore this field" ---------------
_IGNORE_POS = (
    mav.POSITION_TARGET_TYPEMASK_X_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_Z_IGNORE
)
_IGNORE_VEL = (
    mav.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_IGNORE_ACC = (
    mav.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mav.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
_IGNORE_YAW = mav.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mav.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE

TYPE_MASK_VELOCITY = _IGNORE_POS | _IGNORE_ACC | _IGNORE_YAW
"""Velocity only (3527): honoured by PX4 offboard and ArduCopter GUIDED."""
TYPE_MASK_VELOCITY_ACCEL = _IGNORE_POS | _IGNORE_YAW
"""Velocity with acceleration feed-forward (3079)."""
TYPE_MASK_ACCEL = _IGNORE_POS | _IGNORE_VEL | _IGNORE_YAW
"""Acceleration only (3135)."""
TYPE_MASK_POS_VEL_ACCEL = _IGNORE_YAW
"""Position, velocity and acceleration (3072)."""

SETPOINT_KINDS: dict[str, int] = {
    "velocity": TYPE_MASK_VELOCITY,
    "acceleration": TYPE_MASK_ACCEL,
    "velocity+accel": TYPE_MASK_VELOCITY_ACCEL,
}
"""The setpoints without a position (``kind`` of the fleet's ``send_setpoints``) and their
type_masks."""

FULL_STATE = "full-state"
"""``--setpoint full-state``: position + velocity + acceleration (3072) of the commanded state
(see :mod:`showctl.flight.commanded`); the default."""

SETPOINT_MODES: dict[str, int] = {FULL_STATE: TYPE_MASK_POS_VEL_ACCEL, **SETPOINT_KINDS}
"""Every ``--setpoint`` choice and its type_mask."""

DEFAULT_SETPOINT = FULL_STATE
"""The default ``--setpoint``: tracks best on both autopilots (``docs/flying.md``)."""

# --- ids used by fly -------------------------------------------------------------------------
LED_INSTANCE_CUSTOM = 42
"""LED_CONTROL instance meaning "all LEDs" in ArduPilot's MAVLink notify driver."""
LED_PATTERN_CUSTOM = 42
"""LED_CONTROL pattern meaning "custom RGB in custom_bytes"."""

GCS_SYSID = 255
"""Our MAVLink system id (a ground station)."""
GCS_COMPID = mav.MAV_COMP_ID_MISSIONPLANNER
"""Our component id (190, as in the recorded traces)."""
AUTOPILOT_COMPID = mav.MAV_COMP_ID_AUTOPILOT1
"""The autopilot component we address (1)."""


def position_target_local_ned(
    target_system: int,
    *,
    vel_ned_m_s: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    accel_ned_m_s2: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    pos_ned_m: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    type_mask: int = TYPE_MASK_VELOCITY_ACCEL,
    time_boot_ms: int = 0,
    target_component: int = AUTOPILOT_COMPID,
) -> mav.MAVLink_set_position_target_local_ned_message:
    """A ``SET_POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_LOCAL_NED``.

    Parameters
    ----------
    target_system
        Vehicle sysid.
    vel_ned_m_s, accel_ned_m_s2, pos_ned_m
        ``(3,)`` NED velocity (m/s), acceleration (m/s^2) and local position (m). Fields the
        ``type_mask`` ignores are sent as given (zeros by default).
    type_mask
        One of the ``TYPE_MASK_*`` constants.
    time_boot_ms
        Sender time, ms (autopilots ignore it; 0 as in the recorded traces).
    """
    p = [float(x) for x in pos_ned_m]
    v = [float(x) for x in vel_ned_m_s]
    a = [float(x) for x in accel_ned_m_s2]
    return mav.MAVLink_set_position_target_local_ned_message(
        int(time_boot_ms) & 0xFFFFFFFF,
        target_system,
        target_component,
        mav.MAV_FRAME_LOCAL_NED,
        type_mask,
        p[0], p[1], p[2],
        v[0], v[1], v[2],
        a[0], a[1], a[2],
        0.0,
        0.0,
    )  # fmt: skip


SETPOINT_CLASS = mav.MAVLink_set_position_target_local_ned_message
"""The setpoint message (packed many at a time by the connection's ``send_records``)."""


def setpoint_records(
    sysids: Sequence[int] | np.ndarray,
    dtype: np.dtype,  # type: ignore[type-arg]  # a structured dtype of any fields
    *,
    vel_ned_m_s: np.ndarray,
    accel_ned_m_s2: np.ndarray,
    pos_ned_m: np.ndarray | None = None,
    type_mask: int = TYPE_MASK_VELOCITY_ACCEL,
) -> np.ndarray:
    """``(M,)`` payload records of :data:`SETPOINT_CLASS` (``dtype`` its wire layout), the
    messages :func:`position_target_local_ned` builds for ``sysids`` (``(M, 3)`` NED m, m/s,
    m/s^2; no position: zeros)."""
    m = len(sysids)
    rec = np.zeros(m, dtype=dtype)
    rec["target_system"] = np.asarray(sysids, dtype=np.int64)
    rec["target_component"] = AUTOPILOT_COMPID
    rec["coordinate_frame"] = mav.MAV_FRAME_LOCAL_NED
    rec["type_mask"] = type_mask
    for k, axis in enumerate("xyz"):
        if pos_ned_m is not None:
            rec[axis] = pos_ned_m[:, k]
        rec["v" + axis] = vel_ned_m_s[:, k]
        rec["af" + axis] = accel_ned_m_s2[:, k]
    return rec


def setpoints_to_ned(
    vel_show_m_s: np.ndarray, accel_show_m_s2: np.ndarray, heading_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """Rotate ``(N, 3)`` show-frame velocity/acceleration setpoints to NED axes (no offset)."""
    return show_to_ned(vel_show_m_s, heading_deg), show_to_ned(accel_show_m_s2, heading_deg)


def show_setpoint(
    target_system: int,
    vel_show_m_s: np.ndarray,
    accel_show_m_s2: np.ndarray,
    heading_deg: float,
    kind: str = "velocity+accel",
) -> mav.MAVLink_set_position_target_local_ned_message:
    """One vehicle's setpoint from show-frame ``(3,)`` velocity (m/s) and acceleration (m/s^2).

    ``kind`` is a key of :data:`SETPOINT_KINDS`.
    """
    v_ned, a_ned = setpoints_to_ned(
        np.asarray(vel_show_m_s, float), np.asarray(accel_show_m_s2, float), heading_deg
    )
    return position_target_local_ned(
        target_system, vel_ned_m_s=v_ned, accel_ned_m_s2=a_ned, type_mask=SETPOINT_KINDS[kind]
    )


def command_long(
    target_system: int,
    command: int,
    params: Sequence[float] = (),
    *,
    confirmation: int = 0,
    target_component: int = AUTOPILOT_COMPID,
) -> mav.MAVLink_command_long_message:
    """A ``COMMAND_LONG``; ``params`` are param1.. (missing ones are 0)."""
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    if len(p) != 7:
        raise ValueError(f"COMMAND_LONG takes at most 7 params, got {len(params)}")
    return mav.MAVLink_command_long_message(
        target_system, target_component, command, confirmation & 0xFF, *p
    )


def arm(target_system: int, *, confirmation: int = 0) -> mav.MAVLink_command_long_message:
    """MAV_CMD_COMPONENT_ARM_DISARM param1 = 1 (never forced)."""
    return command_long(
        target_system, mav.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], confirmation=confirmation
    )


def disarm(target_system: int, *, confirmation: int = 0) -> mav.MAVLink_command_long_message:
    """MAV_CMD_COMPONENT_ARM_DISARM param1 = 0 (autopilots refuse it in flight)."""
    return command_long(
        target_system, mav.MAV_CMD_COMPONENT_ARM_DISARM, [0.0], confirmation=confirmation
    )


def set_mode(
    target_system: int, main_mode: int, sub_mode: int = 0, *, confirmation: int = 0
) -> mav.MAVLink_command_long_message:
    """MAV_CMD_DO_SET_MODE with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.

    PX4: ``main_mode``/``sub_mode`` are its custom main and sub modes (param2, param3).
    ArduPilot: ``main_mode`` is the mode number (e.g. Copter GUIDED 4), ``sub_mode`` 0.
    """
    return command_long(
        target_system,
        mav.MAV_CMD_DO_SET_MODE,
        [float(mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main_mode), float(sub_mode)],
        confirmation=confirmation,
    )


def takeoff(
    target_system: int, altitude_m: float, *, confirmation: int = 0
) -> mav.MAVLink_command_long_message:
    """MAV_CMD_NAV_TAKEOFF with param7 = altitude (ArduCopter GUIDED: m above home)."""
    return command_long(
        target_system,
        mav.MAV_CMD_NAV_TAKEOFF,
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, float(altitude_m)],
        confirmation=confirmation,
    )


def land(target_system: int, *, confirmation: int = 0) -> mav.MAVLink_command_long_message:
    """MAV_CMD_NAV_LAND here (param4..7 NaN: yaw and position unchanged, as PX4 expects)."""
    nan = math.nan
    return command_long(
        target_system,
        mav.MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, nan, nan, nan, nan],
        confirmation=confirmation,
    )


def return_to_launch(
    target_system: int, *, confirmation: int = 0
) -> mav.MAVLink_command_long_message:
    """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
    return command_long(
        target_system, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, [], confirmation=confirmation
    )


def set_message_interval(
    target_system: int, message_id: int, rate_hz: float, *, confirmation: int = 0
) -> mav.MAVLink_command_long_message:
    """MAV_CMD_SET_MESSAGE_INTERVAL: ``rate_hz`` > 0 sets it, 0 or less disables (-1 us)."""
    interval_us = -1.0 if rate_hz <= 0 else float(round(1e6 / rate_hz))
    return command_long(
        target_system,
        mav.MAV_CMD_SET_MESSAGE_INTERVAL,
        [float(message_id), interval_us],
        confirmation=confirmation,
    )


def request_message(
    target_system: int, message_id: int, *, confirmation: int = 0
) -> mav.MAVLink_command_long_message:
    """MAV_CMD_REQUEST_MESSAGE: send ``message_id`` once (e.g. HOME_POSITION)."""
    return command_long(
        target_system,
        mav.MAV_CMD_REQUEST_MESSAGE,
        [float(message_id)],
        confirmation=confirmation,
    )


def request_data_stream(
    target_system: int, stream_id: int, rate_hz: int, *, start: bool = True
) -> mav.MAVLink_request_data_stream_message:
    """REQUEST_DATA_STREAM (deprecated; older ArduPilot honours it where it ignores intervals)."""
    return mav.MAVLink_request_data_stream_message(
        target_system, AUTOPILOT_COMPID, stream_id, int(rate_hz), 1 if start else 0
    )


def led_control(
    target_system: int, rgb: Sequence[int] | np.ndarray
) -> mav.MAVLink_led_control_message:
    """ArduPilot LED_CONTROL: instance 42, pattern 42, custom bytes ``(r, g, b)`` (0..255)."""
    r, g, b = (int(np.clip(int(c), 0, 255)) for c in rgb)
    return mav.MAVLink_led_control_message(
        target_system,
        AUTOPILOT_COMPID,
        LED_INSTANCE_CUSTOM,
        LED_PATTERN_CUSTOM,
        3,
        [r, g, b] + [0] * 21,
    )


def gcs_heartbeat() -> mav.MAVLink_heartbeat_message:
    """Our HEARTBEAT (type GCS, autopilot INVALID), so autopilots see a live GCS (sent every
    :data:`showctl.link.fleet.GCS_HEARTBEAT_PERIOD_S`)."""
    return mav.MAVLink_heartbeat_message(
        mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE, 3
    )


MAV_RESULT_TEXT: dict[int, str] = {
    mav.MAV_RESULT_ACCEPTED: "accepted",
    mav.MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected",
    mav.MAV_RESULT_DENIED: "denied",
    mav.MAV_RESULT_UNSUPPORTED: "unsupported",
    mav.MAV_RESULT_FAILED: "failed",
    mav.MAV_RESULT_IN_PROGRESS: "in progress",
    6: "cancelled",
}
"""COMMAND_ACK results in words."""


def command_name(command: int) -> str:
    """``MAV_CMD_...`` name of a command id (``"command 31999"`` when unknown)."""
    entry = mav.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"command {command}"


def result_text(result: int) -> str:
    """A COMMAND_ACK result in words."""
    return MAV_RESULT_TEXT.get(result, f"result {result}")
