"""Autopilot flavours: PX4 and ArduCopter as strategy classes with their tables as class data.

A flavour says how a vehicle *looks* on the wire (autopilot id, mode encodings, base_mode flags,
default streams, parameter set and encoding, refusal texts) and how it *interprets* what a ground
station sends (type_mask, frames, mode requests). The emulator owns the state arrays and calls the
flavour for the decisions. Values come from PX4 v1.16 and ArduCopter 4.7 sources and from the
recorded sessions in ``shared/traces`` (see ``sitl/README.md``).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from types import ModuleType
from typing import ClassVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mavc

from sitl.vehicle import VehicleParams


class Behaviour(enum.IntEnum):
    """What the vehicle does in a mode (the emulator implements these, vectorised)."""

    HOLD = 0  #: hold position (on the ground: stay there)
    SETPOINT = 1  #: follow the ground station's setpoints (OFFBOARD / GUIDED)
    TAKEOFF = 2  #: climb to the takeoff altitude, then the flavour's post-takeoff mode
    LAND = 3  #: descend and land where it is
    RTL = 4  #: climb, fly home, land
    SINK = 5  #: no RC: brake horizontally and sink to the ground (PX4 POSCTL without sticks)


@dataclass(frozen=True)
class ModeSpec:
    """One flight mode of a flavour.

    Attributes
    ----------
    name
        The flavour's name for the mode, e.g. ``"AUTO.LOITER"`` or ``"GUIDED"``.
    custom_mode
        HEARTBEAT ``custom_mode`` value of the mode.
    behaviour
        What the emulated vehicle does in it.
    base_flags
        MAV_MODE_FLAG bits (besides CUSTOM_MODE_ENABLED and SAFETY_ARMED) shown in HEARTBEAT.
    can_arm
        Arming is allowed in this mode.
    """

    name: str
    custom_mode: int
    behaviour: Behaviour
    base_flags: int = 0
    can_arm: bool = True


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 ``custom_mode``: ``main << 16 | sub << 24``."""
    return (main << 16) | (sub << 24)


_AUTO_FLAGS = (
    mavc.MAV_MODE_FLAG_AUTO_ENABLED
    | mavc.MAV_MODE_FLAG_GUIDED_ENABLED
    | mavc.MAV_MODE_FLAG_STABILIZE_ENABLED
)
_MANUAL_FLAGS = mavc.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavc.MAV_MODE_FLAG_STABILIZE_ENABLED
_AP_GUIDED_FLAGS = _MANUAL_FLAGS | mavc.MAV_MODE_FLAG_GUIDED_ENABLED

#: MAV_PARAM_TYPE codes
P_INT32 = mavc.MAV_PARAM_TYPE_INT32
P_REAL32 = mavc.MAV_PARAM_TYPE_REAL32
P_INT8 = mavc.MAV_PARAM_TYPE_INT8
P_INT16 = mavc.MAV_PARAM_TYPE_INT16


@dataclass(frozen=True)
class MaskResult:
    """How an autopilot reads one SET_POSITION_TARGET_* type_mask.

    Attributes
    ----------
    use_pos, use_vel, use_acc
        ``(3,)`` bool per NED axis.
    valid
        False: the combination is unsupported and the vehicle stops (brakes and holds).
    """

    use_pos: np.ndarray
    use_vel: np.ndarray
    use_acc: np.ndarray
    valid: bool


class Flavor:
    """Base of the autopilot strategies; subclasses fill the class data."""

    name: ClassVar[str] = ""
    autopilot: ClassVar[int] = 0
    dialect: ClassVar[ModuleType] = mavc
    modes: ClassVar[tuple[ModeSpec, ...]] = ()
    boot_mode: ClassVar[str] = ""
    post_takeoff_mode: ClassVar[str | None] = None
    #: message name -> Hz sent unasked on the link
    default_streams_hz: ClassVar[dict[str, float]] = {}
    #: name -> (default value, MAV_PARAM_TYPE); "{sysid}" placeholder handled by the emulator
    params: ClassVar[dict[str, tuple[float, int]]] = {}
    sysid_param: ClassVar[str] = ""
    param_bytewise: ClassVar[bool] = False
    frames: ClassVar[tuple[int, ...]] = (mavc.MAV_FRAME_LOCAL_NED, mavc.MAV_FRAME_BODY_NED)
    fix_type_ok: ClassVar[int] = mavc.GPS_FIX_TYPE_3D_FIX
    flight_sw_version: ClassVar[int] = 0
    capabilities: ClassVar[int] = 0
    battery_cells: ClassVar[int] = 4
    #: sends a HEARTBEAT right after a mode change (ArduPilot does, PX4 waits for the next)
    heartbeat_on_mode_change: ClassVar[bool] = False
    #: number of COMMAND_ACKs a DO_SET_MODE gets (PX4 v1.16 answers twice)
    set_mode_acks: ClassVar[int] = 1
    #: default dynamics (limits from the flavour's default parameters)
    vehicle_defaults: ClassVar[VehicleParams] = VehicleParams()
    #: VehicleParams field -> (parameter, scale to SI): the live limits follow these parameters
    limit_params: ClassVar[dict[str, tuple[str, float]]] = {}

    def __init__(self) -> None:
        self.mode_names = [m.name for m in self.modes]
        self.behaviour_of = np.array([int(m.behaviour) for m in self.modes], dtype=np.int8)
        self.custom_of = np.array([m.custom_mode for m in self.modes], dtype=np.int64)
        self.flags_of = np.array([m.base_flags for m in self.modes], dtype=np.int64)
        self.can_arm_of = np.array([m.can_arm for m in self.modes], dtype=bool)
        self._by_custom = {m.custom_mode: k for k, m in enumerate(self.modes)}

    def mode_index(self, name: str) -> int:
        """Index of the mode called ``name`` in :attr:`modes`."""
        return self.mode_names.index(name)

    def mode_from_custom(self, custom_mode: int) -> int | None:
        """Index of the mode with this ``custom_mode`` or None if the flavour has no such mode."""
        return self._by_custom.get(int(custom_mode))

    def mode_from_command(
        self, base_mode: float, custom_main: float, custom_sub: float
    ) -> int | None:
        """Mode index asked for by MAV_CMD_DO_SET_MODE params 1-3 (None: unknown mode)."""
        raise NotImplementedError

    def read_type_mask(self, type_mask: int) -> MaskResult:
        """How this autopilot uses the fields of a SET_POSITION_TARGET_LOCAL_NED."""
        raise NotImplementedError

    def read_setpoint(
        self, type_mask: int, finite_pos: np.ndarray, finite_vel: np.ndarray,
        finite_acc: np.ndarray,
    ) -> MaskResult:
        """:meth:`read_type_mask` plus what the autopilot does with NaN in a used field.

        Default (ArduPilot): a used group containing NaN makes the setpoint invalid (stop).
        """
        res = self.read_type_mask(type_mask)
        bad = (np.any(res.use_pos & ~finite_pos) or np.any(res.use_vel & ~finite_vel)
               or np.any(res.use_acc & ~finite_acc))
        if bad:
            z = np.zeros(3, dtype=bool)
            return MaskResult(z, z.copy(), z.copy(), False)
        return res

    def system_status(
        self, armed: np.ndarray, ready: np.ndarray, failsafe: np.ndarray, airborne: np.ndarray
    ) -> np.ndarray:
        """HEARTBEAT ``system_status`` per vehicle (MAV_STATE)."""
        raise NotImplementedError

    def system_status_one(self, armed: bool, ready: bool, failsafe: bool, airborne: bool) -> int:
        """:meth:`system_status` of one vehicle (scalar fast path)."""
        return int(self.system_status(np.array([armed]), np.array([ready]),
                                      np.array([failsafe]), np.array([airborne]))[0])


def _bits(type_mask: int, first: int) -> np.ndarray:
    return np.array([not (type_mask >> (first + k)) & 1 for k in range(3)], dtype=bool)


class PX4Flavor(Flavor):
    """PX4 v1.16 multicopter (SIH SITL as measured)."""

    name = "px4"
    autopilot = mavc.MAV_AUTOPILOT_PX4
    dialect = mavc
    modes = (
        ModeSpec("MANUAL", px4_custom_mode(1), Behaviour.SINK,
                 mavc.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED),
        ModeSpec("ALTCTL", px4_custom_mode(2), Behaviour.SINK, _MANUAL_FLAGS),
        ModeSpec("POSCTL", px4_custom_mode(3), Behaviour.SINK, _MANUAL_FLAGS),
        ModeSpec("AUTO.READY", px4_custom_mode(4, 1), Behaviour.HOLD, _AUTO_FLAGS),
        ModeSpec("AUTO.TAKEOFF", px4_custom_mode(4, 2), Behaviour.TAKEOFF, _AUTO_FLAGS),
        ModeSpec("AUTO.LOITER", px4_custom_mode(4, 3), Behaviour.HOLD, _AUTO_FLAGS),
        ModeSpec("AUTO.MISSION", px4_custom_mode(4, 4), Behaviour.HOLD, _AUTO_FLAGS),
        ModeSpec("AUTO.RTL", px4_custom_mode(4, 5), Behaviour.RTL, _AUTO_FLAGS, can_arm=False),
        ModeSpec("AUTO.LAND", px4_custom_mode(4, 6), Behaviour.LAND, _AUTO_FLAGS, can_arm=False),
        ModeSpec("ACRO", px4_custom_mode(5), Behaviour.SINK, _MANUAL_FLAGS),
        ModeSpec("OFFBOARD", px4_custom_mode(6), Behaviour.SETPOINT,
                 mavc.MAV_MODE_FLAG_STABILIZE_ENABLED),
        ModeSpec("STABILIZED", px4_custom_mode(7), Behaviour.SINK, _MANUAL_FLAGS),
    )
    boot_mode = "AUTO.LOITER"
    post_takeoff_mode = "AUTO.LOITER"
    # Measured on the 14540 ("onboard") link of PX4 v1.16 SIH; the emulator sends these of the
    # ~37 types PX4 streams (the rest are sensor internals a ground station does not need).
    default_streams_hz = {
        "HEARTBEAT": 1.0,
        "SYS_STATUS": 5.0,
        "EXTENDED_SYS_STATE": 5.0,
        "BATTERY_STATUS": 0.5,
        "GPS_RAW_INT": 8.0,
        "GLOBAL_POSITION_INT": 50.0,
        "LOCAL_POSITION_NED": 30.0,
        "ATTITUDE": 100.0,
        "ATTITUDE_QUATERNION": 50.0,
        "HOME_POSITION": 0.5,
        "ALTITUDE": 10.0,
        "VFR_HUD": 10.0,
        "TIMESYNC": 10.0,
        "SYSTEM_TIME": 1.0,
    }
    params = {
        "MAV_SYS_ID": (1, P_INT32),
        "MAV_COMP_ID": (1, P_INT32),
        "SYS_AUTOSTART": (10040, P_INT32),
        "COM_OF_LOSS_T": (1.0, P_REAL32),
        "COM_OBL_RC_ACT": (0, P_INT32),
        "COM_DISARM_PRFLT": (10.0, P_REAL32),
        "COM_DISARM_LAND": (2.0, P_REAL32),
        "COM_RC_IN_MODE": (3, P_INT32),
        "NAV_DLL_ACT": (0, P_INT32),
        "COM_LOW_BAT_ACT": (0, P_INT32),
        "MPC_XY_VEL_MAX": (12.0, P_REAL32),
        "MPC_XY_CRUISE": (5.0, P_REAL32),
        "MPC_Z_VEL_MAX_UP": (3.0, P_REAL32),
        "MPC_Z_VEL_MAX_DN": (1.5, P_REAL32),
        "MPC_ACC_HOR_MAX": (5.0, P_REAL32),
        "MPC_ACC_UP_MAX": (4.0, P_REAL32),
        "MPC_ACC_DOWN_MAX": (3.0, P_REAL32),
        "MPC_TKO_SPEED": (1.5, P_REAL32),
        "MPC_TKO_RAMP_T": (3.0, P_REAL32),
        "MPC_SPOOLUP_TIME": (1.0, P_REAL32),
        "MPC_LAND_SPEED": (0.7, P_REAL32),
        "MPC_LAND_ALT1": (10.0, P_REAL32),
        "MIS_TAKEOFF_ALT": (2.5, P_REAL32),
        "RTL_RETURN_ALT": (60.0, P_REAL32),
        "RTL_DESCEND_ALT": (30.0, P_REAL32),
        "BAT1_N_CELLS": (4, P_INT32),
    }
    sysid_param = "MAV_SYS_ID"
    param_bytewise = True
    frames = (mavc.MAV_FRAME_LOCAL_NED, mavc.MAV_FRAME_BODY_NED)
    fix_type_ok = mavc.GPS_FIX_TYPE_3D_FIX
    flight_sw_version = (1 << 24) | (16 << 16) | (0 << 8) | mavc.FIRMWARE_VERSION_TYPE_OFFICIAL
    capabilities = (
        mavc.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | mavc.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | mavc.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mavc.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mavc.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | mavc.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | mavc.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | mavc.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | mavc.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavc.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | mavc.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    )
    battery_cells = 4
    heartbeat_on_mode_change = False
    set_mode_acks = 2
    # MPC_XY_VEL_MAX 12, MPC_Z_VEL_MAX_UP 3 / DN 1.5, MPC_ACC_HOR_MAX 5, MPC_ACC_UP_MAX 4
    vehicle_defaults = VehicleParams(tau_s=0.5, max_speed_xy_m_s=12.0, max_speed_up_m_s=3.0,
                                     max_speed_down_m_s=1.5, max_accel_xy_m_s2=5.0,
                                     max_accel_z_m_s2=4.0)
    limit_params = {
        "max_speed_xy_m_s": ("MPC_XY_VEL_MAX", 1.0),
        "max_speed_up_m_s": ("MPC_Z_VEL_MAX_UP", 1.0),
        "max_speed_down_m_s": ("MPC_Z_VEL_MAX_DN", 1.0),
        "max_accel_xy_m_s2": ("MPC_ACC_HOR_MAX", 1.0),
        "max_accel_z_m_s2": ("MPC_ACC_UP_MAX", 1.0),
    }

    ARM_DENIED_TEXT = "Arming denied: Resolve system health failures first"

    def mode_from_command(
        self, base_mode: float, custom_main: float, custom_sub: float
    ) -> int | None:
        if not int(base_mode) & mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        main, sub = int(custom_main), int(custom_sub)
        if main == 4 and sub == 0:
            sub = 3  # AUTO without a sub mode: PX4 goes to LOITER
        return self.mode_from_custom(px4_custom_mode(main, sub if main == 4 else 0))

    def read_type_mask(self, type_mask: int) -> MaskResult:
        """PX4: each field is ignored by its own bit; x and y must come in pairs and every axis
        needs a position, velocity or acceleration, else the position controller rejects the
        setpoint (the vehicle brakes)."""
        use_pos = _bits(type_mask, 0)
        use_vel = _bits(type_mask, 3)
        use_acc = _bits(type_mask, 6)
        if type_mask & mavc.POSITION_TARGET_TYPEMASK_FORCE_SET:
            use_acc[:] = False
        return self._px4_check(use_pos, use_vel, use_acc)

    def read_setpoint(
        self, type_mask: int, finite_pos: np.ndarray, finite_vel: np.ndarray,
        finite_acc: np.ndarray,
    ) -> MaskResult:
        """PX4 stores ignored fields as NaN, so a NaN field counts as ignored too."""
        r = self.read_type_mask(type_mask)
        return self._px4_check(r.use_pos & finite_pos, r.use_vel & finite_vel,
                               r.use_acc & finite_acc)

    @staticmethod
    def _px4_check(use_pos: np.ndarray, use_vel: np.ndarray, use_acc: np.ndarray) -> MaskResult:
        paired = use_pos[0] == use_pos[1] and use_vel[0] == use_vel[1] and use_acc[0] == use_acc[1]
        covered = bool(np.all(use_pos | use_vel | use_acc))
        return MaskResult(use_pos, use_vel, use_acc, paired and covered)

    def system_status(
        self, armed: np.ndarray, ready: np.ndarray, failsafe: np.ndarray, airborne: np.ndarray
    ) -> np.ndarray:
        """PX4: UNINIT until it could arm, STANDBY when it could, ACTIVE armed, CRITICAL in a
        failsafe (as the trace shows after the offboard-loss failsafe)."""
        disarmed = np.where(ready, mavc.MAV_STATE_STANDBY, mavc.MAV_STATE_UNINIT)
        armed_st = np.where(failsafe, mavc.MAV_STATE_CRITICAL, mavc.MAV_STATE_ACTIVE)
        return np.where(armed, armed_st, disarmed).astype(np.int64)

    def system_status_one(self, armed: bool, ready: bool, failsafe: bool, airborne: bool) -> int:
        if armed:
            return int(mavc.MAV_STATE_CRITICAL if failsafe else mavc.MAV_STATE_ACTIVE)
        return int(mavc.MAV_STATE_STANDBY if ready else mavc.MAV_STATE_UNINIT)


class ArduPilotFlavor(Flavor):
    """ArduCopter 4.7-dev (SITL as measured)."""

    name = "ardupilot"
    autopilot = mavc.MAV_AUTOPILOT_ARDUPILOTMEGA
    dialect = apm
    # base_mode as ArduCopter computes it (GCS_MAVLINK_Copter::base_mode; LAND as in the trace):
    # STABILIZE and MANUAL_INPUT always, GUIDED for the autonomous modes, never AUTO.
    modes = (
        ModeSpec("STABILIZE", 0, Behaviour.SINK, _MANUAL_FLAGS),
        ModeSpec("ACRO", 1, Behaviour.SINK, _MANUAL_FLAGS),
        ModeSpec("ALT_HOLD", 2, Behaviour.SINK, _MANUAL_FLAGS),
        ModeSpec("AUTO", 3, Behaviour.HOLD, _AP_GUIDED_FLAGS, can_arm=False),
        ModeSpec("GUIDED", 4, Behaviour.SETPOINT, _AP_GUIDED_FLAGS),
        ModeSpec("LOITER", 5, Behaviour.HOLD, _AP_GUIDED_FLAGS),
        ModeSpec("RTL", 6, Behaviour.RTL, _AP_GUIDED_FLAGS, can_arm=False),
        ModeSpec("CIRCLE", 7, Behaviour.HOLD, _AP_GUIDED_FLAGS, can_arm=False),
        ModeSpec("LAND", 9, Behaviour.LAND, _AP_GUIDED_FLAGS, can_arm=False),
        ModeSpec("POSHOLD", 16, Behaviour.HOLD, _AP_GUIDED_FLAGS),
        ModeSpec("BRAKE", 17, Behaviour.HOLD, _AP_GUIDED_FLAGS),
        ModeSpec("SMART_RTL", 21, Behaviour.RTL, _AP_GUIDED_FLAGS, can_arm=False),
    )
    boot_mode = "STABILIZE"
    post_takeoff_mode = None  # a GUIDED takeoff stays in GUIDED and holds at the altitude
    # Stock ArduCopter sends almost nothing unasked (measured): the ground station must ask.
    default_streams_hz = {
        "HEARTBEAT": 1.0,
        "SYS_STATUS": 0.1,
        "HOME_POSITION": 0.1,
        "GPS_GLOBAL_ORIGIN": 0.1,
        "TIMESYNC": 0.1,
    }
    #: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) -> the messages the emulator sends for them
    data_streams: ClassVar[dict[int, tuple[str, ...]]] = {
        mavc.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE"),
        mavc.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
        mavc.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
        mavc.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
        mavc.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "BATTERY_STATUS"),
    }
    params = {
        "MAV_SYSID": (1, P_INT16),
        "GUID_TIMEOUT": (3.0, P_REAL32),
        "GUID_OPTIONS": (0, P_INT32),
        "WPNAV_SPEED": (1000.0, P_REAL32),
        "WPNAV_SPEED_UP": (250.0, P_REAL32),
        "WPNAV_SPEED_DN": (150.0, P_REAL32),
        "WPNAV_ACCEL": (250.0, P_REAL32),
        "LAND_SPEED": (50, P_INT16),
        "LAND_SPEED_HIGH": (0, P_INT16),
        "LAND_ALT_LOW": (1000, P_INT16),
        "RTL_ALT": (1500, P_INT32),
        "DISARM_DELAY": (10, P_INT8),
        "PILOT_TKOFF_ALT": (0.0, P_REAL32),
        "ANGLE_MAX": (3000, P_INT16),
        "BATT_CAPACITY": (3300, P_INT32),
        "NTF_LED_OVERRIDE": (1, P_INT8),
        "FS_GCS_ENABLE": (0, P_INT8),
        "FS_EKF_ACTION": (1, P_INT8),
    }
    sysid_param = "MAV_SYSID"
    param_bytewise = False
    frames = (
        mavc.MAV_FRAME_LOCAL_NED,
        mavc.MAV_FRAME_LOCAL_OFFSET_NED,
        mavc.MAV_FRAME_BODY_NED,
        mavc.MAV_FRAME_BODY_OFFSET_NED,
    )
    fix_type_ok = mavc.GPS_FIX_TYPE_RTK_FIXED  # SITL's simulated GPS reports 6, as in the trace
    flight_sw_version = (4 << 24) | (7 << 16) | (0 << 8) | mavc.FIRMWARE_VERSION_TYPE_DEV
    capabilities = (
        mavc.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | mavc.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | mavc.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | mavc.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mavc.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        | mavc.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | mavc.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | mavc.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mavc.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
        | mavc.MAV_PROTOCOL_CAPABILITY_COMPASS_CALIBRATION
    )
    battery_cells = 3
    heartbeat_on_mode_change = True
    set_mode_acks = 1
    # WPNAV_SPEED 10 m/s, WPNAV_SPEED_UP 2.5 / DN 1.5, WPNAV_ACCEL 2.5 m/s^2; tau so that a 2 m/s
    # velocity step reaches 90 % in 1.4 s as measured in SITL
    vehicle_defaults = VehicleParams(tau_s=0.6, max_speed_xy_m_s=10.0, max_speed_up_m_s=2.5,
                                     max_speed_down_m_s=1.5, max_accel_xy_m_s2=2.5,
                                     max_accel_z_m_s2=2.5)
    limit_params = {
        "max_speed_xy_m_s": ("WPNAV_SPEED", 0.01),
        "max_speed_up_m_s": ("WPNAV_SPEED_UP", 0.01),
        "max_speed_down_m_s": ("WPNAV_SPEED_DN", 0.01),
        "max_accel_xy_m_s2": ("WPNAV_ACCEL", 0.01),
    }

    TEXT_WAIT_HOME = "AHRS: waiting for home"
    TEXT_NEED_POS = "Need Position Estimate"

    def mode_from_command(
        self, base_mode: float, custom_main: float, custom_sub: float
    ) -> int | None:
        if not int(base_mode) & mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return self.mode_from_custom(int(custom_main))

    def read_type_mask(self, type_mask: int) -> MaskResult:
        """ArduCopter: a group (position, velocity, acceleration) is ignored if *any* of its three
        bits is set; position+velocity(+accel), velocity(+accel), accel only and position only are
        supported, anything else stops the vehicle (``mode_guided.init(true)``). Force is not."""
        pos = not type_mask & 0b000000111
        vel = not type_mask & 0b000111000
        acc = not type_mask & 0b111000000
        force = bool(type_mask & mavc.POSITION_TARGET_TYPEMASK_FORCE_SET)
        ones = np.ones(3, dtype=bool)
        zeros = np.zeros(3, dtype=bool)
        if force and acc:
            return MaskResult(zeros, zeros, zeros, False)
        if pos and vel:
            return MaskResult(ones, ones, ones if acc else zeros, True)
        if vel:
            return MaskResult(zeros, ones, ones if acc else zeros, True)
        if acc and not pos:
            return MaskResult(zeros, zeros, ones, True)
        if pos and not acc:
            return MaskResult(ones, zeros, zeros, True)
        return MaskResult(zeros, zeros, zeros, False)

    def system_status(
        self, armed: np.ndarray, ready: np.ndarray, failsafe: np.ndarray, airborne: np.ndarray
    ) -> np.ndarray:
        """ArduCopter: STANDBY on the ground (armed or not), ACTIVE flying, CRITICAL failsafe."""
        st = np.where(armed & airborne, mavc.MAV_STATE_ACTIVE, mavc.MAV_STATE_STANDBY)
        return np.where(failsafe & armed, mavc.MAV_STATE_CRITICAL, st).astype(np.int64)

    def system_status_one(self, armed: bool, ready: bool, failsafe: bool, airborne: bool) -> int:
        if failsafe and armed:
            return int(mavc.MAV_STATE_CRITICAL)
        return int(mavc.MAV_STATE_ACTIVE if armed and airborne else mavc.MAV_STATE_STANDBY)


FLAVORS: dict[str, type[Flavor]] = {"px4": PX4Flavor, "ardupilot": ArduPilotFlavor}


def make_flavor(name: str) -> Flavor:
    """The flavour called ``name`` (``"px4"`` or ``"ardupilot"``)."""
    try:
        return FLAVORS[name]()
    except KeyError:
        raise ValueError(f"flavor: expected one of {sorted(FLAVORS)}, got {name!r}") from None
