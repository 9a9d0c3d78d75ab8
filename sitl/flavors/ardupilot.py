"""ArduCopter 4.7 (SITL as measured): modes, pre-arm reasons, GUIDED, texts, disarm delays."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mavc

from sitl import failsafes, modes
from sitl.flavors.base import MANUAL_FLAGS, Behaviour, Flavor, MaskResult, ModeSpec, Refusal
from sitl.params import ARDUPILOT_PARAMS, P_INT16, P_REAL32, ParamTable
from sitl.vehicle import Command, VehicleParams

if TYPE_CHECKING:
    from sitl.emulator import Emulator

GUIDED_FLAGS = MANUAL_FLAGS | mavc.MAV_MODE_FLAG_GUIDED_ENABLED

GCS_FAILSAFE_MODE = {1: "RTL", 2: "RTL", 3: "SMART_RTL", 4: "SMART_RTL", 5: "LAND", 6: "RTL",
                     7: "BRAKE"}
"""FS_GCS_ENABLE -> the mode the GCS failsafe switches to (Copter 4.7: 1 RTL, 2 RTL or continue
an AUTO mission (deprecated; no missions here: RTL), 3 SmartRTL or RTL, 4 SmartRTL or Land,
5 Land, 6 Auto DO_LAND_START or RTL (no mission here: RTL), 7 Brake or Land). SmartRTL flies
home straight here (no breadcrumbs)."""

PREARM_PERIOD_S = 30.0
"""ArduCopter repeats its first "PreArm: ..." reason this often while disarmed and not ready."""


class ArduPilotFlavor(Flavor):
    """ArduCopter 4.7-dev (SITL as measured)."""

    name = "ardupilot"
    autopilot = mavc.MAV_AUTOPILOT_ARDUPILOTMEGA
    dialect = apm
    # base_mode as ArduCopter computes it (GCS_MAVLINK_Copter::base_mode; LAND as in the trace):
    # STABILIZE and MANUAL_INPUT always, GUIDED for the autonomous modes, never AUTO.
    modes = (
        ModeSpec("STABILIZE", 0, Behaviour.SINK, MANUAL_FLAGS),
        ModeSpec("ACRO", 1, Behaviour.SINK, MANUAL_FLAGS),
        ModeSpec("ALT_HOLD", 2, Behaviour.SINK, MANUAL_FLAGS),
        ModeSpec("AUTO", 3, Behaviour.HOLD, GUIDED_FLAGS, can_arm=False),
        ModeSpec("GUIDED", 4, Behaviour.SETPOINT, GUIDED_FLAGS),
        ModeSpec("LOITER", 5, Behaviour.HOLD, GUIDED_FLAGS),
        ModeSpec("RTL", 6, Behaviour.RTL, GUIDED_FLAGS, can_arm=False),
        ModeSpec("CIRCLE", 7, Behaviour.HOLD, GUIDED_FLAGS, can_arm=False),
        ModeSpec("LAND", 9, Behaviour.LAND, GUIDED_FLAGS, can_arm=False),
        ModeSpec("POSHOLD", 16, Behaviour.HOLD, GUIDED_FLAGS),
        ModeSpec("BRAKE", 17, Behaviour.HOLD, GUIDED_FLAGS),
        ModeSpec("SMART_RTL", 21, Behaviour.RTL, GUIDED_FLAGS, can_arm=False),
    )
    boot_mode = "STABILIZE"
    post_takeoff_mode = None  # a GUIDED takeoff stays in GUIDED and holds at the altitude
    land_mode = "LAND"
    rtl_mode = "RTL"
    # Stock ArduCopter sends almost nothing unasked (measured): the ground station must ask.
    default_streams_hz = {
        "HEARTBEAT": 1.0,
        "SYS_STATUS": 0.1,
        "HOME_POSITION": 0.1,
        "GPS_GLOBAL_ORIGIN": 0.1,
        "TIMESYNC": 0.1,
    }
    data_streams: ClassVar[dict[int, tuple[str, ...]]] = {
        mavc.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE"),
        mavc.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
        mavc.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
        mavc.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
        mavc.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "BATTERY_STATUS"),
    }
    # RTL_CONE_SLOPE (0 off), RTL_CLIMB_MIN (cm), RTL_SPEED (cm/s, 0: WPNAV_SPEED): readable and
    # settable, not modelled (no cone, no extra climb, the return flies the loop's approach)
    params = {**ARDUPILOT_PARAMS, "RTL_CONE_SLOPE": (3.0, P_REAL32),
              "RTL_CLIMB_MIN": (0, P_INT16), "RTL_SPEED": (0, P_INT16)}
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
    vtol_state = mavc.MAV_VTOL_STATE_MC
    heartbeat_on_mode_change = True
    set_mode_acks = 1
    unknown_result = mavc.MAV_RESULT_FAILED
    set_mode_ack_command = mavc.MAVLINK_MSG_ID_SET_MODE
    disarm_denied = (mavc.MAV_RESULT_FAILED, "Disarm: not landed")
    led_control = True
    measured_boot_s = (11.0, 39.0)  # EKF3 uses GPS ~32-41 s after boot
    tcp_server = True
    # WPNAV_SPEED 10 m/s, WPNAV_SPEED_UP 2.5 / DN 1.5, WPNAV_ACCEL 2.5 m/s^2. Loop constants
    # fitted (Nelder-Mead, virtual-time replay of tests/sitl/setpoint_replay.py) on every
    # airborne segment of arducopter-4.7-sitl-setpoint-modes.tlog (velocity steps 53.1-64.1 s,
    # acceleration 64.1-71.1 s, velocity+accel 73.1-83.1 s, full state 86.1-105.1 s and the
    # zero-velocity gaps), weighting velocity and position RMS equally: the demand shaped by
    # 0.11 s and delivered after 0.19 s (the 0.2 s dead time of the velocity step), a 0.74 s
    # velocity loop, position gain 0.58 /s (fit: position RMS 0.07 m on the 2 m/s step, 0.17 m
    # on full state, 0.08 m on velocity+accel). EKF3's velocity agrees with its positions
    # (bias std 0.02-0.03 m/s, measured as for PX4): no drift, it holds at zero velocity.
    vehicle_defaults = VehicleParams(tau_z_s=0.6, tau_s=0.735, kp_pos=0.584, shape_tau_s=0.107,
                                     acc_tau_s=0.188, max_speed_xy_m_s=10.0,
                                     max_speed_up_m_s=2.5, max_speed_down_m_s=1.5,
                                     max_accel_xy_m_s2=2.5, max_accel_z_m_s2=2.5)
    limit_params = {
        "max_speed_xy_m_s": ("WPNAV_SPEED", 0.01),
        "max_speed_up_m_s": ("WPNAV_SPEED_UP", 0.01),
        "max_speed_down_m_s": ("WPNAV_SPEED_DN", 0.01),
        "max_accel_xy_m_s2": ("WPNAV_ACCEL", 0.01),
    }

    TEXT_WAIT_HOME = "AHRS: waiting for home"
    TEXT_NEED_POS = "Need Position Estimate"

    # ------------------------------------------------------------------ mode tables
    def mode_from_command(
        self, base_mode: float, custom_main: float, custom_sub: float
    ) -> int | None:
        if not int(base_mode) & mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return self.mode_from_custom(int(custom_main))

    # ------------------------------------------------------------------ setpoints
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

    def accepts_setpoints(self, emu: Emulator, i: int) -> bool:
        """ArduCopter ignores SET_POSITION_TARGET_* outside GUIDED."""
        return self.mode_names[int(emu.fleet.mode[i])] == "GUIDED"

    def on_setpoint(self, emu: Emulator, i: int, valid: bool) -> None:
        """A new guided target (valid or not) ends a GUIDED takeoff."""
        emu.fleet.takeoff_active[i] = False

    def follows_setpoints(self, emu: Emulator) -> np.ndarray:
        """GUIDED flies setpoints only once airborne: it needs a NAV_TAKEOFF first."""
        f = emu.fleet
        return np.asarray(~f.ground | f.takeoff_active)

    # ------------------------------------------------------------------ readiness
    def arm_reasons(self, emu: Emulator, i: int) -> list[str]:
        """ArduCopter's pre-arm failures of vehicle ``i`` (empty: it may arm)."""
        f = emu.fleet
        reasons = []
        spec = self.modes[int(f.mode[i])]
        needs_pos = spec.behaviour not in (Behaviour.SINK,)
        if not f.gps_ok[i]:
            reasons.append(self.TEXT_WAIT_HOME)
        elif needs_pos and not f.ekf_ok[i]:
            reasons.append(self.TEXT_NEED_POS)
        if not spec.can_arm:
            reasons.append("Mode not armable")
        if f.battery[i] <= 0.1:
            reasons.append("Battery 1 below minimum arming capacity")
        return reasons

    def ready_to_arm(self, emu: Emulator, i: int) -> bool:
        """As ArduCopter reports it (SYS_STATUS PREARM_CHECK): EKF3 uses GPS."""
        return bool(emu.fleet.ekf_ok[i])

    def arm_refusal(self, emu: Emulator, i: int) -> Refusal | None:
        reasons = self.arm_reasons(emu, i)
        if not reasons:
            return None
        return Refusal(mavc.MAV_RESULT_FAILED,
                       tuple((mavc.MAV_SEVERITY_CRITICAL, "Arm: " + r) for r in reasons))

    def on_armed(self, emu: Emulator, i: int) -> None:
        emu.text(i, mavc.MAV_SEVERITY_INFO, "Arming motors")
        emu.send_named(i, "GPS_GLOBAL_ORIGIN")
        emu.send_named(i, "HOME_POSITION")

    def on_disarmed(self, emu: Emulator, i: int, t: float) -> None:
        f = emu.fleet
        f.sp_valid[i] = False
        f.failsafe[i] = False
        f.prearm_next_t_s[i] = t + PREARM_PERIOD_S
        emu.text(i, mavc.MAV_SEVERITY_INFO, "Disarming motors")

    def system_status(self, armed: bool, ready: bool, failsafe: bool, airborne: bool) -> int:
        """STANDBY on the ground (armed or not), ACTIVE flying, CRITICAL failsafe."""
        if failsafe and armed:
            return int(mavc.MAV_STATE_CRITICAL)
        return int(mavc.MAV_STATE_ACTIVE if armed and airborne else mavc.MAV_STATE_STANDBY)

    # ------------------------------------------------------------------ what is reported when
    def gps_time_without_fix(self) -> bool:
        return False

    def global_position_without_fix(self) -> bool:
        return True  # sent when asked, all zeros until the GPS has a fix (as traced)

    def local_position_known(self, emu: Emulator, i: int) -> bool:
        return bool(emu.fleet.ekf_ok[i])  # no local position before the EKF uses GPS

    # ------------------------------------------------------------------ events and failsafes
    def on_boot_events(self, emu: Emulator, t: float, newly_fixed: np.ndarray,
                       newly_ekf: np.ndarray) -> None:
        f = emu.fleet
        for i in np.nonzero(newly_fixed)[0]:
            emu.text(int(i), mavc.MAV_SEVERITY_INFO, "EKF3 IMU0 origin set")
            emu.send_named(int(i), "GPS_GLOBAL_ORIGIN")
            emu.send_named(int(i), "HOME_POSITION")
        for i in np.nonzero(newly_ekf)[0]:
            emu.text(int(i), mavc.MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS")
        due = (~f.armed) & (t >= f.prearm_next_t_s)
        if np.any(due):
            for i in np.nonzero(due)[0]:
                reasons = self.arm_reasons(emu, int(i))
                if reasons:
                    emu.text(int(i), mavc.MAV_SEVERITY_CRITICAL, "PreArm: " + reasons[0])
            f.prearm_next_t_s[due] = t + PREARM_PERIOD_S

    def on_gps_lost(self, emu: Emulator, i: int) -> None:
        emu.text(i, mavc.MAV_SEVERITY_CRITICAL, "EKF Failsafe: changed to LAND Mode")

    def on_battery_critical(self, emu: Emulator, i: int) -> None:
        v = emu.telemetry.voltage(emu)[i]
        emu.text(i, mavc.MAV_SEVERITY_CRITICAL, f"Battery 1 is critical {v:.2f}V used 3000 mAh")

    def setpoint_loss(self, emu: Emulator, t: float) -> None:
        """GUID_TIMEOUT: velocity/acceleration targets alone brake and hold; a position target
        keeps its position with velocity and acceleration zeroed; both stay GUIDED.
        FS_GCS_ENABLE: no HEARTBEAT from the ground station (MAV_GCS_SYSID) for FS_GCS_TIMEOUT
        s, once one was seen, while armed: the action FS_GCS_ENABLE names (on the ground:
        disarm)."""
        f = emu.fleet
        guided = f.mode == self.mode_index("GUIDED")
        since = t - f.last_sp_t_s
        tout = guided & f.sp_timed & f.sp_valid & (since > emu.params.column("GUID_TIMEOUT", t))
        if np.any(tout):
            f.sp_valid[tout] = False
            f.braking[tout] = True
        # a position target (posvelaccel): after GUID_TIMEOUT the velocity and acceleration
        # targets are zeroed and the position target stays (Copter's
        # ModeGuided::posvelaccel_control_run), so the vehicle stops at its last position
        stale = (guided & ~f.sp_timed & f.sp_valid & f.sp_use_pos.all(axis=1)
                 & (since > emu.params.column("GUID_TIMEOUT", t)))
        if np.any(stale):
            f.sp_vel_enu_m_s[stale] = 0.0
            f.sp_acc_enu_m_s2[stale] = 0.0
        p = emu.params
        gcs_lost = (f.armed & ~f.gcs_fs & np.isfinite(f.last_gcs_hb_t_s)
                    & (p.column("FS_GCS_ENABLE", t) > 0)
                    & (t - f.last_gcs_hb_t_s > p.column("FS_GCS_TIMEOUT", t)))
        for i in np.nonzero(gcs_lost)[0]:
            self.gcs_failsafe(emu, int(i), t)
        # RTL over home: RTL_LOIT_TIME, RTL_ALT_FINAL (sitl.failsafes)
        failsafes.rtl_over_home(emu, t, failsafes.ardupilot_rtl_home(emu, t))

    def gcs_failsafe(self, emu: Emulator, i: int, t: float) -> None:
        """Carry out FS_GCS_ENABLE for vehicle ``i`` (Copter 4.7's failsafe_gcs_on_event)."""
        f = emu.fleet
        f.gcs_fs[i] = True
        emu.text(i, mavc.MAV_SEVERITY_CRITICAL, "GCS Failsafe")
        if f.ground[i] and not f.takeoff_active[i]:
            modes.disarm(emu, i, t)  # landed: disarm at once
            return
        act = int(emu.params.values[i]["FS_GCS_ENABLE"])
        target = GCS_FAILSAFE_MODE.get(act, "RTL")
        modes.set_mode(emu, i, self.mode_index(target), t)
        f.failsafe[i] = True

    def is_own_gcs(self, emu: Emulator, i: int, m: Any) -> bool:
        """ArduCopter counts HEARTBEATs from sysid MAV_GCS_SYSID (255) only."""
        return bool(m.get_srcSystem() == int(emu.params.values[i]["MAV_GCS_SYSID"]))

    # ------------------------------------------------------------------ mode changes
    def request_mode(self, emu: Emulator, i: int, cmd: int, idx: int, m: Any) -> None:
        """Modes needing a position are refused when armed without EKF; else one ack, and the
        HEARTBEAT goes out at once."""
        f = emu.fleet
        spec = self.modes[idx]
        needs_pos = spec.behaviour not in (Behaviour.SINK,)
        if f.armed[i] and needs_pos and not f.ekf_ok[i]:
            emu.ack(i, cmd, mavc.MAV_RESULT_FAILED, m)
            emu.text(i, mavc.MAV_SEVERITY_WARNING,
                     f"Mode change to {spec.name} failed: requires position")
            return
        emu.ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
        if int(f.mode[i]) != idx:
            modes.set_mode(emu, i, idx, emu.t)
            f.user_mode[i] = idx

    def on_mode_entered(self, emu: Emulator, i: int, behaviour: Behaviour) -> None:
        """GUIDED keeps a takeoff going and starts by holding (no setpoint yet)."""
        if behaviour == Behaviour.SETPOINT:
            emu.fleet.sp_valid[i] = False
        else:
            emu.fleet.takeoff_active[i] = False

    def takeoff_command(self, emu: Emulator, i: int, cmd: int, p: list[float], m: Any) -> None:
        """NAV_TAKEOFF: in GUIDED, armed and landed; param7 m above home (at least
        PILOT_TKOFF_ALT and 1 m)."""
        f = emu.fleet
        guided = self.mode_names[int(f.mode[i])] == "GUIDED"
        if not (guided and f.armed[i] and f.ground[i]):
            emu.ack(i, cmd, mavc.MAV_RESULT_FAILED, m)
            return
        alt = p[6] if math.isfinite(p[6]) else 0.0
        alt = max(alt, emu.params.values[i]["PILOT_TKOFF_ALT"] / 100.0, 1.0)
        emu.ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
        f.sp_valid[i] = False
        modes.start_takeoff(emu, i, emu.t, alt)

    # ------------------------------------------------------------------ flight
    def shape_climb(self, emu: Emulator, t: float, cmd: Command, climb: np.ndarray,
                    takeoff: np.ndarray) -> np.ndarray:
        """RTL's leg home at RTL_SPEED (0: WPNAV_SPEED), cm/s (sitl.failsafes); then the
        generic first climb."""
        p = emu.params
        speed = p.column("RTL_SPEED", t)
        speed = np.where(speed > 0, speed, p.column("WPNAV_SPEED", t)) / 100.0
        failsafes.rtl_return_leg(emu, cmd, speed, float(np.min(emu.vp.max_accel_xy_m_s2)))
        return super().shape_climb(emu, t, cmd, climb, takeoff)

    def takeoff_speed(self, params: ParamTable) -> tuple[float, float]:
        return 1.0, 1.0  # ArduCopter GUIDED takeoff climbs at about 1 m/s (measured)

    def land_speed(self, params: ParamTable, z_m: np.ndarray) -> np.ndarray:
        slow = params.first("LAND_SPEED") / 100.0
        fast = (params.first("LAND_SPEED_HIGH") or params.first("WPNAV_SPEED_DN")) / 100.0
        alt1 = params.first("LAND_ALT_LOW") / 100.0
        return np.where(z_m > alt1, fast, slow)

    def rtl_alt_m(self, params: ParamTable, i: int) -> float:
        return params.values[i]["RTL_ALT"] / 100.0  # cm; 0: return at the current altitude

    def landing(self, emu: Emulator, t: float, g: np.ndarray, beh: np.ndarray,
                landing_beh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Landed 1 s after touchdown; disarm 2 s after touchdown in LAND/RTL (as recorded: the
        land detector's land_complete, then the mode disarms), else DISARM_DELAY s (10; 0:
        never) armed on the ground ("Delay before automatic disarm in seconds after landing
        touchdown detection. A value of zero disables auto disarm"); "SIM Hit ground" at
        touchdown."""
        f = emu.fleet
        armed = f.armed
        landed = g & (~armed | ~f.has_flown | (f.ground_t_s >= 1.0))
        disarm_land = armed & landing_beh & g & (f.ground_t_s >= 2.0)
        delay = emu.params.column("DISARM_DELAY", t)  # 0: auto-disarm off
        disarm_idle = (armed & g & ~f.takeoff_active & (delay > 0)
                       & (f.ground_t_s >= delay))
        touchdown = landing_beh & g & armed & (f.ground_t_s > 0) & (f.ground_t_s <= 0.0101)
        for i in np.nonzero(touchdown)[0]:
            v = float(self.land_speed(emu.params, np.array([0.0]))[0])
            emu.text(int(i), mavc.MAV_SEVERITY_INFO, f"SIM Hit ground at {abs(v):.6f} m/s")
        return landed, disarm_land | disarm_idle


__all__ = ["ArduPilotFlavor"]
