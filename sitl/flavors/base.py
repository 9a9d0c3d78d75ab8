"""The autopilot behaviour interface: mode tables, readiness, refusals, failsafes, landing.

A flavour says how a vehicle *looks* on the wire (autopilot id, mode encodings, base_mode flags,
default streams, parameters, refusal texts) and how it *behaves* where autopilots differ: when it
may arm and what it says when it refuses, how it answers mode requests and takeoff commands,
its setpoint-loss failsafe, its land detector and auto-disarm. The emulator owns the state
arrays (:class:`sitl.state.FleetState`) and the loop; it calls these methods and never asks
which flavour it runs. Values come from the PX4 v1.16 and ArduCopter 4.7 sources and from the
recorded sessions in ``tests/data/traces`` (see ``sitl/README.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from pymavlink.dialects.v20 import common as mavc

from sitl.params import ParamSpec, ParamTable
from sitl.state import Behaviour
from sitl.vehicle import Command, VehicleParams

if TYPE_CHECKING:
    from sitl.emulator import Emulator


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


@dataclass(frozen=True)
class Refusal:
    """A refused command: the COMMAND_ACK result and the STATUSTEXTs that explain it.

    Attributes
    ----------
    result
        MAV_RESULT of the COMMAND_ACK.
    texts
        ``(severity, text)`` pairs sent after the ack.
    """

    result: int
    texts: tuple[tuple[int, str], ...] = ()


SENSORS_PRESENT = (
    mavc.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavc.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavc.MAV_SYS_STATUS_SENSOR_3D_MAG | mavc.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavc.MAV_SYS_STATUS_SENSOR_GPS | mavc.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavc.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavc.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavc.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavc.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavc.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavc.MAV_SYS_STATUS_AHRS
    | mavc.MAV_SYS_STATUS_SENSOR_BATTERY | mavc.MAV_SYS_STATUS_PREARM_CHECK
)
"""SYS_STATUS sensor bits of an emulated quadrotor."""


class Flavor:
    """Base of the autopilot behaviours; subclasses fill the class data and the methods."""

    name: ClassVar[str] = ""
    autopilot: ClassVar[int] = 0
    dialect: ClassVar[ModuleType] = mavc
    modes: ClassVar[tuple[ModeSpec, ...]] = ()
    boot_mode: ClassVar[str] = ""
    post_takeoff_mode: ClassVar[str | None] = None
    land_mode: ClassVar[str] = ""
    rtl_mode: ClassVar[str] = ""
    #: message name -> Hz sent unasked on the link
    default_streams_hz: ClassVar[dict[str, float]] = {}
    #: REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) -> messages (empty: the request is ignored)
    data_streams: ClassVar[dict[int, tuple[str, ...]]] = {}
    #: name -> (default value, MAV_PARAM_TYPE), see :mod:`sitl.params`
    params: ClassVar[ParamSpec] = {}
    sysid_param: ClassVar[str] = ""
    param_bytewise: ClassVar[bool] = False
    frames: ClassVar[tuple[int, ...]] = (mavc.MAV_FRAME_LOCAL_NED, mavc.MAV_FRAME_BODY_NED)
    fix_type_ok: ClassVar[int] = mavc.GPS_FIX_TYPE_3D_FIX
    flight_sw_version: ClassVar[int] = 0
    capabilities: ClassVar[int] = 0
    battery_cells: ClassVar[int] = 4
    vtol_state: ClassVar[int] = mavc.MAV_VTOL_STATE_UNDEFINED
    #: sends a HEARTBEAT right after a mode change (ArduPilot does, PX4 waits for the next)
    heartbeat_on_mode_change: ClassVar[bool] = False
    #: number of COMMAND_ACKs a DO_SET_MODE gets (PX4 v1.16 answers twice)
    set_mode_acks: ClassVar[int] = 1
    #: COMMAND_ACK result for an unknown mode or an unknown requested message
    unknown_result: ClassVar[int] = mavc.MAV_RESULT_UNSUPPORTED
    #: the command id a SET_MODE message is acknowledged with
    set_mode_ack_command: ClassVar[int] = mavc.MAV_CMD_DO_SET_MODE
    #: ``(result, text)`` of a disarm refused in the air
    disarm_denied: ClassVar[tuple[int, str]] = (mavc.MAV_RESULT_DENIED, "")
    #: LED_CONTROL sets the LEDs (ArduPilot's scripting pattern 42)
    led_control: ClassVar[bool] = False
    #: ``(GPS fix, ready to arm)`` s after boot as measured on the stock SITL (command line default)
    measured_boot_s: ClassVar[tuple[float, float]] = (1.0, 2.0)
    #: can listen as a TCP server (ArduPilot SITL's serial ports)
    tcp_server: ClassVar[bool] = False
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

    # ------------------------------------------------------------------ mode tables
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

    def mode_from_set_mode(self, base_mode: int, custom_mode: int) -> int | None:
        """Mode index asked for by a SET_MODE message (None: unknown or not a custom mode)."""
        if not base_mode & mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None
        return self.mode_from_custom(custom_mode)

    # ------------------------------------------------------------------ setpoints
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

    def accepts_setpoints(self, emu: Emulator, i: int) -> bool:
        """SET_POSITION_TARGET_* is taken in the current mode (else ignored)."""
        return True

    def on_setpoint(self, emu: Emulator, i: int, valid: bool) -> None:
        """After a setpoint was stored (``valid``) or refused: flavour side effects."""

    def follows_setpoints(self, emu: Emulator) -> np.ndarray:
        """``(N,)`` bool: which vehicles in a SETPOINT mode may fly their setpoint now."""
        return np.ones(emu.n, dtype=bool)

    # ------------------------------------------------------------------ readiness
    def ready_to_arm(self, emu: Emulator, i: int) -> bool:
        """Vehicle ``i`` would accept an ARM now (HEARTBEAT and SYS_STATUS show it)."""
        raise NotImplementedError

    def arm_refusal(self, emu: Emulator, i: int) -> Refusal | None:
        """Why an ARM of vehicle ``i`` is refused now (None: it arms)."""
        raise NotImplementedError

    def on_armed(self, emu: Emulator, i: int) -> None:
        """Right after an accepted ARM (announcements)."""

    def on_disarmed(self, emu: Emulator, i: int, t: float) -> None:
        """Right after a disarm (mode and failsafe bookkeeping, announcements)."""

    def sensor_bits(self, emu: Emulator, i: int) -> tuple[int, int, int]:
        """SYS_STATUS ``(present, enabled, health)`` sensor bits of vehicle ``i``."""
        f = emu.fleet
        present = SENSORS_PRESENT
        health = present
        if not f.gps_ok[i]:
            health &= ~mavc.MAV_SYS_STATUS_SENSOR_GPS
        if not f.ekf_ok[i]:
            health &= ~mavc.MAV_SYS_STATUS_AHRS
        if not self.ready_to_arm(emu, i):
            health &= ~mavc.MAV_SYS_STATUS_PREARM_CHECK
        if f.battery[i] <= 0.1:
            health &= ~mavc.MAV_SYS_STATUS_SENSOR_BATTERY
        return present, present, health

    def system_status(self, armed: bool, ready: bool, failsafe: bool, airborne: bool) -> int:
        """HEARTBEAT ``system_status`` (MAV_STATE) of one vehicle."""
        raise NotImplementedError

    # ------------------------------------------------------------------ what is reported when
    def home_known(self, emu: Emulator, i: int) -> bool:
        """HOME_POSITION can be reported for vehicle ``i``."""
        return bool(emu.fleet.gps_ok[i])

    def origin_known(self, emu: Emulator, i: int) -> bool:
        """GPS_GLOBAL_ORIGIN can be reported for vehicle ``i``."""
        return bool(emu.fleet.gps_ok[i])

    def gps_time_without_fix(self) -> bool:
        """GPS_RAW_INT carries its time_usec before the fix (PX4) or 0 (ArduPilot)."""
        return True

    def global_position_without_fix(self) -> bool:
        """GLOBAL_POSITION_INT is sent (all zeros) before the fix."""
        return False

    def local_position_known(self, emu: Emulator, i: int) -> bool:
        """LOCAL_POSITION_NED can be reported for vehicle ``i``."""
        return True

    # ------------------------------------------------------------------ events and failsafes
    def on_boot_events(self, emu: Emulator, t: float, newly_fixed: np.ndarray,
                       newly_ekf: np.ndarray) -> None:
        """GPS fix / estimator readiness just happened for the vehicles flagged; periodic
        pre-arm announcements."""

    def on_gps_lost(self, emu: Emulator, i: int) -> None:
        """GPS lost while flying (before the landing the loop starts)."""

    def on_battery_critical(self, emu: Emulator, i: int) -> None:
        """Battery critical (before the landing the loop starts when flying)."""

    def setpoint_loss(self, emu: Emulator, t: float) -> None:
        """The link-loss failsafes: setpoints (offboard / guided timeout) and the ground
        station's HEARTBEATs (vectorised check, acts on the vehicles concerned)."""

    def is_own_gcs(self, emu: Emulator, i: int, m: Any) -> bool:
        """HEARTBEAT ``m`` comes from vehicle ``i``'s own ground station (feeds its GCS
        failsafe)."""
        return bool(getattr(m, "type", None) == mavc.MAV_TYPE_GCS)

    # ------------------------------------------------------------------ mode changes
    def request_mode(self, emu: Emulator, i: int, cmd: int, idx: int, m: Any) -> None:
        """A ground station asks for mode ``idx`` (known): acknowledge and maybe change."""
        raise NotImplementedError

    def on_mode_entered(self, emu: Emulator, i: int, behaviour: Behaviour) -> None:
        """After the mode changed to one of ``behaviour`` (not TAKEOFF; that starts a climb)."""
        emu.fleet.takeoff_active[i] = False

    def on_mode_command(self, emu: Emulator, i: int, idx: int) -> None:
        """After NAV_LAND / NAV_RETURN_TO_LAUNCH switched to mode ``idx``."""
        emu.fleet.user_mode[i] = idx

    def takeoff_command(self, emu: Emulator, i: int, cmd: int, p: list[float], m: Any) -> None:
        """MAV_CMD_NAV_TAKEOFF (params ``p[0..6]``)."""
        raise NotImplementedError

    # ------------------------------------------------------------------ flight
    def default_takeoff_alt_m(self, params: ParamTable, i: int) -> float:
        """Takeoff height above home when a mode change starts the takeoff, m."""
        return 1.0

    def takeoff_speed(self, params: ParamTable) -> tuple[float, float]:
        """``(climb speed m/s, ramp time s)`` of a takeoff."""
        raise NotImplementedError

    def takeoff_ramp_fraction(self, t: float, t0: np.ndarray, ramp_s: float) -> np.ndarray:
        """Fraction of the takeoff climb speed allowed ``t - t0`` s after the takeoff began."""
        out: np.ndarray = np.clip((t - t0) / max(ramp_s, 1e-6), 0.0, 1.0)
        return out

    def shape_climb(self, emu: Emulator, t: float, cmd: Command, climb: np.ndarray,
                    takeoff: np.ndarray) -> np.ndarray:
        """Adjust ``cmd`` for the first climb of landed vehicles; returns ``(N,)`` bool: the
        vehicles that may leave the ground now (``climb``: asked to go up; ``takeoff``: in a
        takeoff)."""
        return np.asarray(climb & emu.fleet.armed & takeoff, dtype=bool)

    def land_speed(self, params: ParamTable, z_m: np.ndarray) -> np.ndarray:
        """Descent speed (positive, m/s) at heights ``z_m`` in LAND."""
        raise NotImplementedError

    def rtl_alt_m(self, params: ParamTable, i: int) -> float:
        """Minimum return altitude of vehicle ``i``'s RTL above its home, m (0: return at the
        current altitude)."""
        raise NotImplementedError

    def landing(self, emu: Emulator, t: float, g: np.ndarray, beh: np.ndarray,
                landing_beh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Land detector and auto-disarm: ``(landed, disarm)`` ``(N,)`` bool.

        ``g``: touching the ground; ``beh``: behaviour per vehicle; ``landing_beh``: in a
        landing behaviour (LAND, or RTL's landing phase).
        """
        raise NotImplementedError

    def live_limits(self, params: ParamTable, t: float) -> VehicleParams:
        """The default dynamics with the limits read from the parameters."""
        from dataclasses import replace

        fields: dict[str, Any] = {
            f: params.column(name, t) * scale for f, (name, scale) in self.limit_params.items()
        }
        return replace(self.vehicle_defaults, **fields)


AUTO_FLAGS = (
    mavc.MAV_MODE_FLAG_AUTO_ENABLED
    | mavc.MAV_MODE_FLAG_GUIDED_ENABLED
    | mavc.MAV_MODE_FLAG_STABILIZE_ENABLED
)
MANUAL_FLAGS = mavc.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavc.MAV_MODE_FLAG_STABILIZE_ENABLED


__all__ = [
    "AUTO_FLAGS",
    "MANUAL_FLAGS",
    "SENSORS_PRESENT",
    "Behaviour",
    "Flavor",
    "MaskResult",
    "ModeSpec",
    "Refusal",
]
