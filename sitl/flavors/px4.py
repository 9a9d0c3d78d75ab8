"""PX4 v1.16 multicopter (SIH SITL as measured): modes, readiness, offboard, land detector."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink.dialects.v20 import common as mavc

from sitl import failsafes, modes
from sitl.flavors.base import (
    AUTO_FLAGS,
    MANUAL_FLAGS,
    SENSORS_PRESENT,
    Behaviour,
    Flavor,
    MaskResult,
    ModeSpec,
    Refusal,
)
from sitl.params import P_INT32, PX4_PARAMS, ParamTable
from sitl.vehicle import Command, VehicleParams

if TYPE_CHECKING:
    from sitl.emulator import Emulator


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4 ``custom_mode``: ``main << 16 | sub << 24``."""
    return (main << 16) | (sub << 24)


def _bits(type_mask: int, first: int) -> np.ndarray:
    return np.array([not (type_mask >> (first + k)) & 1 for k in range(3)], dtype=bool)


#: COM_OBL_RC_ACT value -> the mode the offboard-loss failsafe switches to (PX4 v1.16:
#: 0 Position mode, 1 Altitude mode, 2 Manual, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm;
#: without RC the first three sink, as recorded; 6 and 7 stop the motors: OFFBOARD_LOSS_OFF)
OFFBOARD_LOSS_MODE = {0: "POSCTL", 1: "ALTCTL", 2: "MANUAL", 3: "AUTO.RTL", 4: "AUTO.LAND",
                      5: "AUTO.LOITER"}
OFFBOARD_LOSS_OFF = (6, 7)

LAND_DETECT_S = 3.5
"""PX4's land detector: time on the ground (in an auto or offboard mode) before "landed"."""

OFFBOARD_STREAM_S = 1.0
"""OFFBOARD is entered only after this long of an uninterrupted setpoint stream (>= 2 Hz)."""


class PX4Flavor(Flavor):
    """PX4 v1.16 multicopter (SIH SITL as measured)."""

    name = "px4"
    autopilot = mavc.MAV_AUTOPILOT_PX4
    dialect = mavc
    modes = (
        ModeSpec("MANUAL", px4_custom_mode(1), Behaviour.SINK,
                 mavc.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED),
        ModeSpec("ALTCTL", px4_custom_mode(2), Behaviour.SINK, MANUAL_FLAGS),
        ModeSpec("POSCTL", px4_custom_mode(3), Behaviour.SINK, MANUAL_FLAGS),
        ModeSpec("AUTO.READY", px4_custom_mode(4, 1), Behaviour.HOLD, AUTO_FLAGS),
        ModeSpec("AUTO.TAKEOFF", px4_custom_mode(4, 2), Behaviour.TAKEOFF, AUTO_FLAGS),
        ModeSpec("AUTO.LOITER", px4_custom_mode(4, 3), Behaviour.HOLD, AUTO_FLAGS),
        ModeSpec("AUTO.MISSION", px4_custom_mode(4, 4), Behaviour.HOLD, AUTO_FLAGS),
        ModeSpec("AUTO.RTL", px4_custom_mode(4, 5), Behaviour.RTL, AUTO_FLAGS, can_arm=False),
        ModeSpec("AUTO.LAND", px4_custom_mode(4, 6), Behaviour.LAND, AUTO_FLAGS, can_arm=False),
        ModeSpec("ACRO", px4_custom_mode(5), Behaviour.SINK, MANUAL_FLAGS),
        ModeSpec("OFFBOARD", px4_custom_mode(6), Behaviour.SETPOINT,
                 mavc.MAV_MODE_FLAG_STABILIZE_ENABLED),
        ModeSpec("STABILIZED", px4_custom_mode(7), Behaviour.SINK, MANUAL_FLAGS),
    )
    boot_mode = "AUTO.LOITER"
    post_takeoff_mode = "AUTO.LOITER"
    land_mode = "AUTO.LAND"
    rtl_mode = "AUTO.RTL"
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
    # RTL_CONE_ANG: the return-altitude cone (0 off, 25-90 deg; readable/settable, not modelled)
    params = {**PX4_PARAMS, "RTL_CONE_ANG": (45, P_INT32)}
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
    vtol_state = mavc.MAV_VTOL_STATE_UNDEFINED
    heartbeat_on_mode_change = False
    set_mode_acks = 2
    unknown_result = mavc.MAV_RESULT_UNSUPPORTED
    set_mode_ack_command = mavc.MAV_CMD_DO_SET_MODE
    disarm_denied = (mavc.MAV_RESULT_TEMPORARILY_REJECTED, "Disarming denied: not landed")
    led_control = False  # no standard RGB message
    measured_boot_s = (1.5, 3.5)  # fix ~1.5 s, EKF2 fuses GPS and the checks pass ~3-4.5 s
    tcp_server = False
    # MPC_XY_VEL_MAX 12, MPC_Z_VEL_MAX_UP 3 / DN 1.5, MPC_ACC_HOR_MAX 5, MPC_ACC_UP_MAX 4.
    # Loop constants fitted (Nelder-Mead, virtual-time replay of tests/sitl/setpoint_replay.py)
    # on every airborne segment of px4-1.16-sih-setpoint-modes.tlog (velocity steps 21.6-29.6 s
    # and the zero-velocity gaps, acceleration 29.6-36.6 s, velocity+accel 38.6-48.6 s, full
    # state 51.6-70.6 s), weighting the reported-velocity RMS and 0.3 x the position RMS: the
    # velocity PI loop on a draggy airframe (SIH_KDV 1 N/(m/s) on 1 kg: drag 0.72 /s fitted)
    # gives the measured 2 m/s -> 1.3-1.65 m/s step and the 0.5-0.6 s full-state lag (fit:
    # reported velocity RMS 0.10 m/s on the step, 0.32 m/s and position RMS 0.46 m on full
    # state). The velocity estimate's bias (EKF2 in SIH): measured from LOCAL_POSITION_NED as
    # (integral of the reported velocity - displacement) over 1 s windows, 18.6-72.5 s: std 0.22
    # m/s north / 0.20 east, correlation falling to 1/e in 2.5-3 s -> Gauss-Markov with tau 3 s
    # and sigma 0.22 / sqrt(3 / 2) = 0.18 m/s per sqrt(s). In velocity control it walks the
    # position (C: 3 m north in 10 s while the reported velocity said 0).
    vehicle_defaults = VehicleParams(tau_z_s=0.5, tau_s=0.90, kp_pos=1.21, vel_ki_s2=0.27,
                                     drag_per_s=0.72, acc_tau_s=0.14, drift_sigma_m_s=0.18,
                                     drift_tau_s=3.0,
                                     max_speed_xy_m_s=12.0, max_speed_up_m_s=3.0,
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

    # ------------------------------------------------------------------ mode tables
    def mode_from_command(
        self, base_mode: float, custom_main: float, custom_sub: float
    ) -> int | None:
        if not int(base_mode) & mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        main, sub = int(custom_main), int(custom_sub)
        if main == 4 and sub == 0:
            sub = 3  # AUTO without a sub mode: PX4 goes to LOITER
        return self.mode_from_custom(px4_custom_mode(main, sub if main == 4 else 0))

    def mode_from_set_mode(self, base_mode: int, custom_mode: int) -> int | None:
        """PX4 also takes (main, sub) with the sub mode missing, as DO_SET_MODE does."""
        if not base_mode & mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        idx = self.mode_from_custom(custom_mode)
        if idx is None:
            main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
            idx = self.mode_from_command(base_mode, main, sub)
        return idx

    # ------------------------------------------------------------------ setpoints
    def read_type_mask(self, type_mask: int) -> MaskResult:
        """PX4: each field is ignored by its own bit; x and y must come in pairs and every axis
        needs a position, velocity or acceleration, else the position controller rejects the
        setpoint (the vehicle brakes)."""
        use_pos = _bits(type_mask, 0)
        use_vel = _bits(type_mask, 3)
        use_acc = _bits(type_mask, 6)
        if type_mask & mavc.POSITION_TARGET_TYPEMASK_FORCE_SET:
            use_acc[:] = False
        return self._check(use_pos, use_vel, use_acc)

    def read_setpoint(
        self, type_mask: int, finite_pos: np.ndarray, finite_vel: np.ndarray,
        finite_acc: np.ndarray,
    ) -> MaskResult:
        """PX4 stores ignored fields as NaN, so a NaN field counts as ignored too."""
        r = self.read_type_mask(type_mask)
        return self._check(r.use_pos & finite_pos, r.use_vel & finite_vel, r.use_acc & finite_acc)

    @staticmethod
    def _check(use_pos: np.ndarray, use_vel: np.ndarray, use_acc: np.ndarray) -> MaskResult:
        paired = use_pos[0] == use_pos[1] and use_vel[0] == use_vel[1] and use_acc[0] == use_acc[1]
        covered = bool(np.all(use_pos | use_vel | use_acc))
        return MaskResult(use_pos, use_vel, use_acc, bool(paired and covered))

    # ------------------------------------------------------------------ readiness
    def offboard_stream_ok(self, emu: Emulator, i: int) -> bool:
        """Setpoints arrive (< 0.5 s apart) and have for more than :data:`OFFBOARD_STREAM_S`."""
        f, t = emu.fleet, emu.t
        return bool(t - f.last_sp_t_s[i] < 0.5 and t - f.stream_start_t_s[i] > OFFBOARD_STREAM_S)

    def ready_to_arm(self, emu: Emulator, i: int) -> bool:
        """EKF2 fuses GPS (the health checks pass), the mode can arm, OFFBOARD has its stream,
        the battery is above its minimum."""
        f = emu.fleet
        m = int(f.mode[i])
        if not (f.gps_ok[i] and f.ekf_ok[i] and self.can_arm_of[m]):
            return False
        if self.mode_names[m] == "OFFBOARD" and not self.offboard_stream_ok(emu, i):
            return False
        return bool(f.battery[i] > 0.1)

    def arm_refusal(self, emu: Emulator, i: int) -> Refusal | None:
        if self.ready_to_arm(emu, i):
            return None
        return Refusal(mavc.MAV_RESULT_TEMPORARILY_REJECTED,
                       ((mavc.MAV_SEVERITY_CRITICAL, self.ARM_DENIED_TEXT),))

    def sensor_bits(self, emu: Emulator, i: int) -> tuple[int, int, int]:
        """PX4 reports the GPS as present (and healthy) only once EKF2 fuses it, which is when
        the arming checks pass (the recorded session: the GPS bit appears in SYS_STATUS with
        PREARM_CHECK and HEARTBEAT STANDBY, 2 s after HOME_POSITION). MAVSDK's
        ``is_global_position_ok`` reads this bit."""
        present, enabled, health = super().sensor_bits(emu, i)
        if not emu.fleet.ekf_ok[i]:
            gps = mavc.MAV_SYS_STATUS_SENSOR_GPS
            present, enabled, health = present & ~gps, enabled & ~gps, health & ~gps
        return present, enabled, health

    def system_status(self, armed: bool, ready: bool, failsafe: bool, airborne: bool) -> int:
        """UNINIT until it could arm, STANDBY when it could, ACTIVE armed, CRITICAL in a
        failsafe (as the trace shows after the offboard-loss failsafe)."""
        if armed:
            return int(mavc.MAV_STATE_CRITICAL if failsafe else mavc.MAV_STATE_ACTIVE)
        return int(mavc.MAV_STATE_STANDBY if ready else mavc.MAV_STATE_UNINIT)

    def on_disarmed(self, emu: Emulator, i: int, t: float) -> None:
        """After a failsafe or a landing PX4 returns to the mode the user last chose (a takeoff
        becomes LOITER); setpoints stay valid."""
        f = emu.fleet
        if f.failsafe[i] or self.behaviour_of[f.mode[i]] == Behaviour.LAND:
            um = int(f.user_mode[i])
            if self.behaviour_of[um] == Behaviour.TAKEOFF:
                um = self.mode_index("AUTO.LOITER")
            f.mode[i] = um
        f.failsafe[i] = False

    # ------------------------------------------------------------------ what is reported when
    def origin_known(self, emu: Emulator, i: int) -> bool:
        return True  # PX4 sends its EKF origin from boot on (announced once at the fix)

    # ------------------------------------------------------------------ events and failsafes
    def on_boot_events(self, emu: Emulator, t: float, newly_fixed: np.ndarray,
                       newly_ekf: np.ndarray) -> None:
        for i in np.nonzero(newly_fixed)[0]:
            emu.send_named(int(i), "GPS_GLOBAL_ORIGIN")  # announced once (as traced)

    def setpoint_loss(self, emu: Emulator, t: float) -> None:
        """Offboard loss: > COM_OF_LOSS_T without setpoints -> the mode COM_OBL_RC_ACT names."""
        f = emu.fleet
        off = f.armed & (f.mode == self.mode_index("OFFBOARD"))
        lost = off & (t - f.last_sp_t_s > emu.params.column("COM_OF_LOSS_T", t) + 0.2)
        for i in np.nonzero(lost)[0]:
            act = int(emu.params.values[int(i)]["COM_OBL_RC_ACT"])
            if act in OFFBOARD_LOSS_OFF:  # flight termination / disarm: the motors stop
                emu.text(int(i), mavc.MAV_SEVERITY_CRITICAL, "Failsafe: offboard lost, "
                         + ("terminating" if act == 6 else "disarming"))
                modes.disarm(emu, int(i), t)
                continue
            target = OFFBOARD_LOSS_MODE.get(act, "AUTO.LAND")
            modes.set_mode(emu, int(i), self.mode_index(target), t)
            f.failsafe[i] = True
        # Return mode over home: RTL_DESCEND_ALT, RTL_LAND_DELAY (sitl.failsafes)
        failsafes.rtl_over_home(emu, t, failsafes.px4_rtl_home(emu, t))

    # ------------------------------------------------------------------ mode changes
    def request_mode(self, emu: Emulator, i: int, cmd: int, idx: int, m: Any) -> None:
        """OFFBOARD without > 1 s of setpoints: PX4 v1.16 answers twice, ACCEPTED then the
        commander's TEMPORARILY_REJECTED, and stays. Else the mode is taken (AUTO.TAKEOFF while
        disarmed too: it takes off once armed), acknowledged twice."""
        if self.mode_names[idx] == "OFFBOARD" and not self.offboard_stream_ok(emu, i):
            emu.ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
            emu.ack(i, cmd, mavc.MAV_RESULT_TEMPORARILY_REJECTED, m)
            return
        modes.set_mode(emu, i, idx, emu.t)
        emu.fleet.user_mode[i] = idx
        emu.fleet.failsafe[i] = False
        for _ in range(self.set_mode_acks):
            emu.ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)

    def on_mode_command(self, emu: Emulator, i: int, idx: int) -> None:
        """A LAND/RTL asked for in a failsafe does not become the user's intended mode."""
        f = emu.fleet
        if not f.failsafe[i]:
            f.user_mode[i] = idx
        f.failsafe[i] = False

    def takeoff_command(self, emu: Emulator, i: int, cmd: int, p: list[float], m: Any) -> None:
        """NAV_TAKEOFF: param7 is AMSL; at least MIS_TAKEOFF_ALT above home (said when raised);
        AUTO.TAKEOFF, then LOITER. Accepted disarmed too."""
        t = emu.t
        home_alt = emu.telemetry.home_geo(emu, i)[2]
        min_alt = emu.params.values[i]["MIS_TAKEOFF_ALT"]
        rel = min_alt
        if math.isfinite(p[6]):
            rel = p[6] - home_alt
            if rel < min_alt:
                if rel < min_alt - 0.1:
                    emu.text(i, mavc.MAV_SEVERITY_CRITICAL,
                             f"Using minimum takeoff altitude: {min_alt:.2f} m")
                rel = min_alt
        idx = self.mode_index("AUTO.TAKEOFF")
        emu.ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
        modes.set_mode(emu, i, idx, t)
        emu.fleet.user_mode[i] = idx
        emu.fleet.failsafe[i] = False
        modes.start_takeoff(emu, i, t, rel)

    # ------------------------------------------------------------------ flight
    def default_takeoff_alt_m(self, params: ParamTable, i: int) -> float:
        return params.values[i]["MIS_TAKEOFF_ALT"]

    def takeoff_speed(self, params: ParamTable) -> tuple[float, float]:
        return params.first("MPC_TKO_SPEED"), params.first("MPC_TKO_RAMP_T")

    def takeoff_ramp_fraction(self, t: float, t0: np.ndarray, ramp_s: float) -> np.ndarray:
        return np.ones_like(t0)  # the generic takeoff ramp of shape_climb applies

    def shape_climb(self, emu: Emulator, t: float, cmd: Command, climb: np.ndarray,
                    takeoff: np.ndarray) -> np.ndarray:
        """PX4 TakeoffHandling: after MPC_SPOOLUP_TIME since arming, the first climb of a landed
        vehicle ramps its upward speed from 0 over MPC_TKO_RAMP_T (any mode, offboard too).
        (Also where Return mode's leg home is flown: at MPC_XY_CRUISE, sitl.failsafes.)"""
        f, p = emu.fleet, emu.params
        failsafes.rtl_return_leg(emu, cmd, p.column("MPC_XY_CRUISE", t),
                                 float(np.min(emu.vp.max_accel_xy_m_s2)))
        spool, ramp_t = p.first("MPC_SPOOLUP_TIME"), max(p.first("MPC_TKO_RAMP_T"), 1e-3)
        start = (f.armed & f.ground & climb & ~np.isfinite(f.ramp_t0_s)
                 & (t >= f.armed_t_s + spool))
        f.ramp_t0_s[start] = t
        ramping = f.armed & np.isfinite(f.ramp_t0_s) & (t - f.ramp_t0_s < ramp_t)
        if np.any(ramping):
            frac = np.clip((t - f.ramp_t0_s[ramping]) / ramp_t, 0.0, 1.0)
            up = np.where(cmd.use_vel[ramping, 2], np.maximum(cmd.vel_enu_m_s[ramping, 2], 0.0),
                          p.first("MPC_TKO_SPEED"))
            pz = cmd.use_pos[ramping, 2]
            vz = np.where(
                pz, emu.vp.kp_pos * (cmd.pos_enu_m[ramping, 2] - f.kin.pos_enu_m[ramping, 2]),
                cmd.vel_enu_m_s[ramping, 2],
            )
            idx = np.nonzero(ramping)[0]
            cmd.use_pos[idx, 2] = False
            cmd.use_vel[idx, 2] = True
            cmd.vel_enu_m_s[idx, 2] = np.minimum(vz, up * frac)
        return np.asarray(climb & f.armed & (t >= f.ramp_t0_s), dtype=bool)

    def land_speed(self, params: ParamTable, z_m: np.ndarray) -> np.ndarray:
        slow = params.first("MPC_LAND_SPEED")
        fast = params.first("MPC_Z_VEL_MAX_DN")
        alt1 = params.first("MPC_LAND_ALT1")
        return np.where(z_m > alt1, fast, slow)

    def rtl_alt_m(self, params: ParamTable, i: int) -> float:
        return params.values[i]["RTL_RETURN_ALT"]

    def landing(self, emu: Emulator, t: float, g: np.ndarray, beh: np.ndarray,
                landing_beh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Land detector: on the ground ~3.5 s in an auto/offboard mode (not without sticks);
        disarm COM_DISARM_LAND s after detection (2; -1 never), or COM_DISARM_PRFLT s after an
        arming without takeoff (10; <= 0 never), as PX4's commander does."""
        f = emu.fleet
        armed = f.armed
        looks_landed = g & armed & (beh != Behaviour.SINK)
        f.land_detect_s = np.where(looks_landed, f.land_detect_s + emu.dt_s, 0.0)
        detect = looks_landed & (f.land_detect_s >= LAND_DETECT_S)
        never = armed & ~f.has_flown
        landed = ~armed & g | detect | (never & g)
        prflt = emu.params.column("COM_DISARM_PRFLT", t)  # <= 0: disabled
        disarm_prflt = never & ~np.isfinite(f.ramp_t0_s) & (prflt > 0) & (
            t - f.armed_t_s > prflt)
        after_land = emu.params.column("COM_DISARM_LAND", t)  # -1 (< 0): never on landing
        disarm_land = f.has_flown & detect & (after_land >= 0) & (
            f.land_detect_s >= LAND_DETECT_S + after_land)
        f.ramp_t0_s[(detect & f.has_flown) | ~armed] = np.inf
        disarm = armed & (disarm_prflt | disarm_land) & ~f.takeoff_active
        return landed, disarm


__all__ = ["PX4Flavor", "SENSORS_PRESENT", "px4_custom_mode"]
