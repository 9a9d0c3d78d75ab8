"""The MAVSDK 4.x in-process backend (``fly --backend mavsdk``), PX4 only.

:class:`MavsdkFleet` is a :class:`~showctl.link.fleet.Fleet` whose vehicles are MAVSDK systems:
MAVSDK owns the UDP connections, discovers the systems and keeps their telemetry (its callbacks,
from MAVSDK's threads, fill the same per-vehicle state and arrays as the pymavlink fleet), and the
messages fly builds are carried out with MAVSDK's plugins instead of being sent raw:

=================================  ==========================================================
fly sends                          MAVSDK does
=================================  ==========================================================
SET_POSITION_TARGET_LOCAL_NED      ``Offboard.set_velocity_ned`` (masks 3527, 3079: MAVSDK has
                                   no velocity + acceleration without position, so the
                                   feed-forward is dropped) or ``set_acceleration_ned`` (3135)
ARM / DISARM                       ``Action.arm`` / ``Action.disarm`` (async, result as ack)
DO_SET_MODE OFFBOARD               ``Offboard.start``
NAV_LAND / RETURN_TO_LAUNCH        ``Action.land`` / ``Action.return_to_launch``
SET_MESSAGE_INTERVAL               ``Telemetry.set_rate_*`` for the loop's position; others are
                                   MAVSDK's business (acknowledged locally)
LED_CONTROL, HEARTBEAT             nothing (PX4 has no RGB message; MAVSDK sends heartbeats)
=================================  ==========================================================

So the fly sequence (checks, waves, show clock, abort, landing) is the same code for both
backends. Not supported here: signing, TCP, ArduPilot (use the pymavlink backend).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.errors import LinkError, UsageError
from showctl.link.autopilot import (
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    PX4_AUTO_MISSION,
    PX4_AUTO_READY,
    PX4_AUTO_RTL,
    PX4_AUTO_TAKEOFF,
    PX4_MAIN_ACRO,
    PX4_MAIN_ALTCTL,
    PX4_MAIN_AUTO,
    PX4_MAIN_MANUAL,
    PX4_MAIN_OFFBOARD,
    PX4_MAIN_POSCTL,
    PX4_MAIN_STABILIZED,
    PX4Strategy,
)
from showctl.link.connection import EndpointSpec
from showctl.link.fleet import Fleet, StatusText


def _px4(main: int, sub: int = 0) -> int:
    return PX4Strategy.custom_mode(main, sub)


# MAVSDK Telemetry.FlightMode value -> PX4 custom_mode (what the HEARTBEAT would say)
_FLIGHT_MODE_TO_CUSTOM = {
    1: _px4(PX4_MAIN_AUTO, PX4_AUTO_READY),
    2: _px4(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF),
    3: _px4(PX4_MAIN_AUTO, PX4_AUTO_LOITER),
    4: _px4(PX4_MAIN_AUTO, PX4_AUTO_MISSION),
    5: _px4(PX4_MAIN_AUTO, PX4_AUTO_RTL),
    6: _px4(PX4_MAIN_AUTO, PX4_AUTO_LAND),
    7: _px4(PX4_MAIN_OFFBOARD),
    9: _px4(PX4_MAIN_MANUAL),
    10: _px4(PX4_MAIN_ALTCTL),
    11: _px4(PX4_MAIN_POSCTL),
    12: _px4(PX4_MAIN_ACRO),
    13: _px4(PX4_MAIN_STABILIZED),
}
# MAVSDK Telemetry.LandedState -> MAV_LANDED_STATE
_LANDED = {0: 0, 1: 1, 2: 2, 3: 3, 4: 4}
# MAVSDK Telemetry.FixType -> GPS_FIX_TYPE (same numbering: none 0 .. rtk fixed 6)
# MAVSDK ActionResult / OffboardResult SUCCESS (1) -> MAV_RESULT_ACCEPTED, others -> FAILED/DENIED
_RESULT_SUCCESS = 1


def _ack_of(result: Any) -> int:
    code = int(result)
    if code == _RESULT_SUCCESS:
        return mav.MAV_RESULT_ACCEPTED
    name = getattr(result, "name", "")
    if "DENIED" in name:
        return mav.MAV_RESULT_DENIED
    if "UNSUPPORTED" in name:
        return mav.MAV_RESULT_UNSUPPORTED
    if "BUSY" in name or "TEMPORARILY" in name:
        return mav.MAV_RESULT_TEMPORARILY_REJECTED
    return mav.MAV_RESULT_FAILED


class _Counters:
    """The receive-side counters fly reads from a network (signing is not used here)."""

    def __init__(self) -> None:
        self.bad_signature: dict[int, int] = {}
        self.unsigned_while_signing: dict[int, int] = {}
        self.signed_without_key: dict[int, int] = {}
        self.sent = 0
        self.packets = 0


class _MavsdkNetwork:
    """Stands in for :class:`~showctl.link.connection.Network` (description and counters)."""

    def __init__(self, index: int, specs: Sequence[EndpointSpec]) -> None:
        self.index = index
        self.specs = list(specs)
        self.counters = _Counters()

    def describe(self) -> str:
        if len(self.specs) == 1:
            return f"mavsdk udpin://{self.specs[0].host}:{self.specs[0].port}"
        first, last = self.specs[0], self.specs[-1]
        return f"mavsdk udpin://{first.host}:{first.port}..{last.port} ({len(self.specs)} ports)"

    def close(self) -> None:
        pass


class MavsdkFleet(Fleet):
    """A fleet of PX4 vehicles reached through MAVSDK (see the module docstring).

    Parameters
    ----------
    specs
        UDP endpoints to listen on (``udpin://HOST:PORT`` each).
    clock
        Monotonic clock, s.
    """

    def __init__(
        self, specs: Sequence[EndpointSpec], *, clock: Callable[[], float] = time.monotonic
    ) -> None:
        from mavsdk import ComponentType, Configuration, LogLevel, Mavsdk, log_subscribe

        super().__init__([], flavor="px4", clock=clock)
        self.mavsdk_warnings: list[str] = []

        def quiet(level: Any, message: str, _file: str | None, _line: int) -> bool:
            # MAVSDK logs every discovery at Debug/Info on stdout; keep warnings for the report
            if int(level) >= int(LogLevel.WARN):
                self.mavsdk_warnings.append(message)
            return True

        log_subscribe(quiet)
        self.networks = [_MavsdkNetwork(0, specs)]  # type: ignore[list-item]
        cap = max(64, 2 * len(specs))
        self.pos_ned_m = np.full((cap, 3), np.nan)
        self.vel_ned_m_s = np.zeros((cap, 3))
        self.pos_t_s = np.full(cap, -np.inf)
        self._lock = threading.Lock()
        self._mavsdk = Mavsdk(
            Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        )
        for s in specs:
            res = self._mavsdk.add_any_connection(f"udpin://{s.host}:{s.port}")
            if int(res) != 0:  # ConnectionResult.SUCCESS
                raise LinkError(f"MAVSDK cannot listen on UDP {s.host}:{s.port}: {res}")
        self._plugins: dict[int, dict[str, Any]] = {}
        self._sent = 0

    # --- discovery and telemetry ---------------------------------------------------------------
    def _attach(self, system: Any) -> None:
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.offboard import Offboard
        from mavsdk.plugins.telemetry import Telemetry

        sysid = int(system.get_system_id())
        if sysid in self._plugins or sysid == 0:
            return
        v = self._vehicle(0, sysid)
        v.autopilot = mav.MAV_AUTOPILOT_PX4
        v.strategy = PX4Strategy()
        tel = Telemetry(system)
        p = {
            "system": system,
            "telemetry": tel,
            "offboard": Offboard(system),
            "action": Action(system),
        }
        self._plugins[sysid] = p
        i = v.index

        def alive() -> None:
            v.heartbeat_t_s = self.clock()

        def on_pv(d: Any, _ud: Any) -> None:
            now = self.clock()
            self.pos_ned_m[i] = (d.position.north_m, d.position.east_m, d.position.down_m)
            self.vel_ned_m_s[i] = (d.velocity.north_m_s, d.velocity.east_m_s, d.velocity.down_m_s)
            self.pos_t_s[i] = now
            v.received += 1

        def on_position(d: Any, _ud: Any) -> None:
            now = self.clock()
            if not np.isfinite(d.latitude_deg) or (d.latitude_deg == 0 and d.longitude_deg == 0):
                return
            v.global_t_s = now
            v.lat_deg, v.lon_deg, v.alt_m = d.latitude_deg, d.longitude_deg, d.absolute_altitude_m
            if not v.offset_frozen and now - self.pos_t_s[i] < 0.3:
                q = self.pos_ned_m[i]
                v.offset_samples.append(
                    (v.lat_deg, v.lon_deg, v.alt_m, float(q[0]), float(q[1]), float(q[2]))
                )
            v.received += 1

        def on_mode(d: Any, _ud: Any) -> None:
            v.custom_mode = _FLIGHT_MODE_TO_CUSTOM.get(int(d), 0)
            alive()

        def on_armed(d: Any, _ud: Any) -> None:
            base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            v.base_mode = base | (mav.MAV_MODE_FLAG_SAFETY_ARMED if bool(d) else 0)
            alive()

        def on_gps(d: Any, _ud: Any) -> None:
            v.gps_fix_type = int(d.fix_type)

        def on_battery(d: Any, _ud: Any) -> None:
            if d.remaining_percent == d.remaining_percent:  # not NaN
                pct = float(d.remaining_percent)
                v.battery_pct = pct * 100.0 if pct <= 1.0 else pct

        def on_landed(d: Any, _ud: Any) -> None:
            v.landed_state = _LANDED.get(int(d), 0)

        def on_text(d: Any, _ud: Any) -> None:
            st = StatusText(self.clock(), int(d.type), str(d.text))
            v.texts.append(st)
            if self.on_text is not None:
                self.on_text(v, st)

        tel.subscribe_position_velocity_ned(on_pv)
        tel.subscribe_position(on_position)
        tel.subscribe_flight_mode(on_mode)
        tel.subscribe_armed(on_armed)
        tel.subscribe_gps_info(on_gps)
        tel.subscribe_battery(on_battery)
        tel.subscribe_landed_state(on_landed)
        tel.subscribe_status_text(on_text)

    def poll(self, timeout_s: float = 0.0) -> int:
        """Let MAVSDK's threads deliver telemetry; attach newly discovered systems."""
        if timeout_s > 0:
            time.sleep(timeout_s)
        if self._mavsdk.system_count() > len(self._plugins):
            for system in self._mavsdk.get_systems():
                if system.has_autopilot():
                    self._attach(system)
        return 0

    # --- sending: fly's messages carried out with MAVSDK's plugins ------------------------------
    def send(self, key: tuple[int, int], msg: Any) -> bool:
        from mavsdk.plugins.offboard import AccelerationNed, VelocityNedYaw

        p = self._plugins.get(key[1])
        if p is None:
            return False
        v = self.vehicles[key]
        t = msg.get_type()
        self._sent += 1
        self.networks[0].counters.sent = self._sent
        if t == "SET_POSITION_TARGET_LOCAL_NED":
            if msg.type_mask == 3135:
                p["offboard"].set_acceleration_ned(AccelerationNed(msg.afx, msg.afy, msg.afz))
            else:
                p["offboard"].set_velocity_ned(VelocityNedYaw(msg.vx, msg.vy, msg.vz, 0.0))
            return True
        if t != "COMMAND_LONG":
            return True  # LED_CONTROL, HEARTBEAT, REQUEST_DATA_STREAM: nothing to do here
        cmd = int(msg.command)

        def ack(result: Any, _ud: Any = None, cmd: int = cmd) -> None:
            code = _ack_of(result)
            v.acks[cmd] = (code, self.clock())
            if code != mav.MAV_RESULT_ACCEPTED and self.on_refusal is not None:
                self.on_refusal(v, cmd, code)

        if cmd == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                p["action"].arm_async(ack)
            else:
                p["action"].disarm_async(ack)
        elif cmd == mav.MAV_CMD_DO_SET_MODE and int(msg.param2) == PX4_MAIN_OFFBOARD:
            p["offboard"].start_async(ack)
        elif cmd == mav.MAV_CMD_NAV_LAND or (
            cmd == mav.MAV_CMD_DO_SET_MODE
            and int(msg.param2) == PX4_MAIN_AUTO
            and int(msg.param3) == PX4_AUTO_LAND
        ):
            p["action"].land_async(ack)
        elif cmd == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            p["action"].return_to_launch_async(ack)
        elif cmd == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if int(msg.param1) == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED and msg.param2 > 0:
                p["telemetry"].set_rate_position_velocity_ned(1e6 / msg.param2)
            v.acks[cmd] = (mav.MAV_RESULT_ACCEPTED, self.clock())
        else:
            v.acks[cmd] = (mav.MAV_RESULT_UNSUPPORTED, self.clock())
        return True

    def messages_lost(self) -> int:
        return 0  # MAVSDK does not expose sequence gaps per system

    def close(self) -> None:
        self._plugins.clear()
        try:
            self._mavsdk.destroy()
        except Exception:  # noqa: BLE001 - closing must not mask the flight's outcome
            pass


def open_mavsdk_fleet(
    udp: Sequence[str], *, signing_key: str | None = None, tcp: Sequence[str] = ()
) -> MavsdkFleet:
    """A :class:`MavsdkFleet` listening on the ``--udp`` specs (one network)."""
    from showctl.link.connection import parse_udp_spec

    if signing_key:
        raise UsageError("--backend mavsdk does not do MAVLink signing: use the pymavlink backend")
    if tcp:
        raise UsageError("--backend mavsdk listens on --udp only (PX4): use pymavlink for --tcp")
    specs = [e for s in udp for e in parse_udp_spec(s)]
    if not specs:
        raise UsageError("--backend mavsdk needs --udp SPEC (or --sitl)")
    return MavsdkFleet(specs)
