"""What the vehicles stream and when: the per-vehicle schedule and the message builders.

Each builder ``(emu, i) -> Outgoing | None`` makes one message of vehicle ``i`` from the state
arrays (None: the autopilot would not send it now; the flavour says when). Intervals follow
SET_MESSAGE_INTERVAL (-1 off, 0 default, > 0 us) and REQUEST_DATA_STREAM (groups from the
flavour). Frames: GLOBAL_POSITION_INT / HOME_POSITION / GPS_GLOBAL_ORIGIN are geodetic; local
NED is about each vehicle's boot point.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import common as mavc

from sitl.config import STREAM_NAMES
from sitl.flavors.base import Flavor
from sitl.wire import Outgoing, encoder, out

if TYPE_CHECKING:
    from sitl.emulator import Emulator

Builder = Callable[["Emulator", int], "Outgoing | None"]

Geo = tuple[float, float, float]

GEO_STREAMS = ("GPS_RAW_INT", "GLOBAL_POSITION_INT", "ALTITUDE", "VFR_HUD")
"""Streams that report the geodetic position (converted only for the vehicles due one)."""


class Telemetry:
    """The stream schedule of N vehicles plus the per-tick caches the builders share.

    Parameters
    ----------
    n
        Number of vehicles.
    defaults_hz
        ``{message name: Hz}`` sent unasked (the flavour's table with the config's overrides).
    known_ids
        Message ids the dialect knows (SET_MESSAGE_INTERVAL of others fails).
    rng
        Draws the initial phases (streams of different vehicles do not send in lockstep).
    """

    def __init__(self, n: int, defaults_hz: dict[str, float], known_ids: set[int],
                 rng: np.random.Generator) -> None:
        self.names = list(STREAM_NAMES)
        self.default_s = np.full(len(STREAM_NAMES), np.inf)
        for k, name in enumerate(STREAM_NAMES):
            hz = defaults_hz.get(name, 0.0)
            self.default_s[k] = 1.0 / hz if hz > 0 else np.inf
        self.interval_s = np.tile(self.default_s, (n, 1))
        phase = rng.random((n, len(STREAM_NAMES)))
        self.next_due_s = np.where(
            np.isfinite(self.interval_s), phase * np.minimum(self.interval_s, 1.0), np.inf
        )
        self.msg_ids = {name: int(getattr(mavc, f"MAVLINK_MSG_ID_{name}")) for name in STREAM_NAMES}
        self._stream_of_id = {v: k for k, v in enumerate(self.msg_ids.values())}
        self._known = known_ids
        self._geo_t = -1.0
        self._geo = np.zeros((n, 3))
        self._geo_row_t = np.full(n, -1.0)
        self._geo_cols = [k for k, name in enumerate(STREAM_NAMES) if name in GEO_STREAMS]
        self._home_geo: dict[int, tuple[Geo, Geo]] = {}
        """Vehicle -> (home ENU m, its lat, lon, alt): converted again only when home moves."""
        self._ned_t = -1.0
        self._ned_pos_a = np.zeros((n, 3))
        self._ned_vel_a = np.zeros((n, 3))
        self._ned_list_t = -1.0
        self._ned_pos: list[list[float]] = []
        self._ned_vel: list[list[float]] = []

    # ------------------------------------------------------------------ schedule
    def set_interval(self, i: int, msg_id: int, interval_us: float, t: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 disables, 0 restores the default, > 0 sets (us).

        Returns False when the message id is not one the dialect knows.
        """
        if msg_id not in self._known:
            return False
        k = self._stream_of_id.get(int(msg_id))
        if k is None:
            return True  # known message this emulator does not produce: accepted, nothing sent
        if interval_us < 0:
            iv = np.inf
        elif interval_us == 0:
            iv = self.default_s[k]
        else:
            iv = interval_us * 1e-6
        self.interval_s[i, k] = iv
        self.next_due_s[i, k] = t if np.isfinite(iv) else np.inf
        return True

    def set_rate(self, i: int, name: str, hz: float, t: float) -> None:
        """Stream ``name`` of vehicle ``i`` at ``hz`` from now (0: off)."""
        k = self.names.index(name)
        if hz <= 0:
            self.interval_s[i, k] = np.inf
            self.next_due_s[i, k] = np.inf
        else:
            self.interval_s[i, k] = 1.0 / hz
            self.next_due_s[i, k] = t

    def run(self, emu: Emulator, t: float) -> None:
        """Send every stream message due at sim time ``t`` (silent vehicles skipped)."""
        due = self.next_due_s <= t
        if not due.any():
            return
        silent = emu.faults.silent_at_s <= t
        geo_rows = due[:, self._geo_cols].any(axis=1) & ~silent
        if emu.batching and geo_rows.any():
            self.prepare_geodetic(emu, np.flatnonzero(geo_rows))
        for k in np.nonzero(due.any(axis=0))[0]:
            name = self.names[k]
            idx = np.nonzero(due[:, k])[0]
            iv = self.interval_s[idx, k]
            # keep the schedule (a late tick is made up at the next one) unless far behind
            nd = self.next_due_s[idx, k] + iv
            self.next_due_s[idx, k] = np.where(nd <= t - 0.25, t + iv, nd)
            batch = BATCH.get(name) if emu.fast_out else None
            if batch is not None:  # the whole group at once (same bytes, see sitl.wire.frames)
                rows, rec = batch(emu, idx[~silent[idx]])
                emu.send_batch(rows, rec, name)
                continue
            build = BUILDERS[name]
            for i in idx:
                if silent[i]:
                    continue
                msg = build(emu, int(i))
                if msg is not None:
                    emu.send(int(i), msg)
                    emu.msgs_out_by_type[name] = emu.msgs_out_by_type.get(name, 0) + 1

    # ------------------------------------------------------------------ shared per tick
    def geodetic(self, emu: Emulator) -> np.ndarray:
        """``(N, 3)`` lat deg, lon deg, alt m AMSL of the true positions (cached per tick)."""
        if self._geo_t != emu.t:
            p = emu.fleet.kin.pos_enu_m
            lat0, lon0, h0 = emu.home_geo
            lat, lon, alt = pymap3d.enu2geodetic(p[:, 0], p[:, 1], p[:, 2], lat0, lon0, h0)
            self._geo = np.stack([lat, lon, alt], axis=1)
            self._geo_t = emu.t
            self._geo_row_t[:] = emu.t
        return self._geo

    def prepare_geodetic(self, emu: Emulator, idx: np.ndarray) -> None:
        """Convert the rows ``idx`` only (the vehicles due a geodetic message this tick; the
        conversion is elementwise, so each row is what :meth:`geodetic` gives)."""
        todo = idx[self._geo_row_t[idx] != emu.t]
        if len(todo) == 0:
            return
        p = emu.fleet.kin.pos_enu_m[todo]
        lat0, lon0, h0 = emu.home_geo
        lat, lon, alt = pymap3d.enu2geodetic(p[:, 0], p[:, 1], p[:, 2], lat0, lon0, h0)
        self._geo[todo] = np.stack([lat, lon, alt], axis=1)
        self._geo_row_t[todo] = emu.t

    def geo(self, emu: Emulator, i: int) -> np.ndarray:
        """Lat deg, lon deg, alt m AMSL of vehicle ``i`` now (:meth:`geodetic`'s row)."""
        if self._geo_row_t[i] != emu.t:
            self.geodetic(emu)
        row: np.ndarray = self._geo[i]
        return row

    def local_ned_arrays(self, emu: Emulator) -> tuple[np.ndarray, np.ndarray]:
        """``(N, 3)`` reported local NED positions (m, about each boot point, with the configured
        noise) and velocities (m/s), computed for all vehicles once per tick."""
        if self._ned_t != emu.t:
            d = emu.fleet.kin.pos_enu_m - emu.start_enu_m
            v = emu.fleet.kin.vel_est_enu_m_s  # what the estimator believes
            pos = np.stack([d[:, 1], d[:, 0], -d[:, 2]], axis=1)
            if emu.cfg.faults.pos_noise_m > 0:
                pos = pos + emu.faults.noise(pos.shape)
            self._ned_pos_a = pos
            self._ned_vel_a = np.stack([v[:, 1], v[:, 0], -v[:, 2]], axis=1)
            self._ned_t = emu.t
        return self._ned_pos_a, self._ned_vel_a

    def local_ned(self, emu: Emulator, i: int) -> tuple[list[float], list[float]]:
        """:meth:`local_ned_arrays` of vehicle ``i`` as lists."""
        pos, vel = self.local_ned_arrays(emu)
        if self._ned_list_t != self._ned_t:
            self._ned_pos = pos.tolist()
            self._ned_vel = vel.tolist()
            self._ned_list_t = self._ned_t
        return self._ned_pos[i], self._ned_vel[i]

    @staticmethod
    def home_geo(emu: Emulator, i: int) -> tuple[float, float, float]:
        """Home of vehicle ``i``: lat deg, lon deg, alt m AMSL."""
        h = emu.fleet.home_enu_m[i]
        key = (float(h[0]), float(h[1]), float(h[2]))
        cache = emu.telemetry._home_geo
        hit = cache.get(i)
        if hit is not None and hit[0] == key:
            return hit[1]
        lat0, lon0, h0 = emu.home_geo
        lat, lon, alt = pymap3d.enu2geodetic(h[0], h[1], h[2], lat0, lon0, h0)
        val = (float(lat), float(lon), float(alt))
        cache[i] = (key, val)
        return val

    @staticmethod
    def voltage(emu: Emulator) -> np.ndarray:
        """``(N,)`` battery voltage, V (linear in the remaining charge)."""
        return np.asarray(emu.flavor.battery_cells * (3.5 + 0.7 * emu.fleet.battery))


def on_request_data_stream(emu: Emulator, i: int, m: Any) -> None:
    """REQUEST_DATA_STREAM: the flavour's groups (none: ignored, as PX4 does)."""
    groups = emu.flavor.data_streams
    ids = list(groups) if m.req_stream_id == mavc.MAV_DATA_STREAM_ALL else [m.req_stream_id]
    on = m.start_stop != 0 and m.req_message_rate != 0
    for g in ids:
        for name in groups.get(g, ()):
            emu.telemetry.set_rate(i, name, float(m.req_message_rate) if on else 0.0, emu.t)


def on_timesync(emu: Emulator, i: int, m: Any) -> None:
    """TIMESYNC request (tc1 == 0): answered with our clock and the request's ts1."""
    if m.tc1 == 0:
        emu.send(i, out(mavc.MAVLink_timesync_message, int(emu.t * 1e9), m.ts1))


# ---------------------------------------------------------------------- message builders
def _boot_ms(emu: Emulator) -> int:
    return int(emu.t * 1000) & 0xFFFFFFFF


def msg_heartbeat(emu: Emulator, i: int) -> Outgoing:
    f, fl = emu.fleet, emu.flavor
    m = int(f.mode[i])
    base = mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | int(fl.flags_of[m])
    if f.armed[i]:
        base |= mavc.MAV_MODE_FLAG_SAFETY_ARMED
    st = fl.system_status(bool(f.armed[i]), fl.ready_to_arm(emu, i), bool(f.failsafe[i]),
                          not bool(f.ground[i]))
    return out(mavc.MAVLink_heartbeat_message, mavc.MAV_TYPE_QUADROTOR, fl.autopilot, base,
               int(fl.custom_of[m]), st, 3)


def msg_sys_status(emu: Emulator, i: int) -> Outgoing:
    f = emu.fleet
    present, enabled, health = emu.flavor.sensor_bits(emu, i)
    v_mv = int(Telemetry.voltage(emu)[i] * 1000)
    cur = int(1500 if f.armed[i] and not f.ground[i] else 50)
    return out(mavc.MAVLink_sys_status_message, present, enabled, health, 150, v_mv, cur,
               int(round(f.battery[i] * 100)), 0, 0, 0, 0, 0, 0)


def msg_ext_sys_state(emu: Emulator, i: int) -> Outgoing:
    return out(mavc.MAVLink_extended_sys_state_message, emu.flavor.vtol_state,
               int(emu.fleet.landed_state[i]))


def msg_battery(emu: Emulator, i: int) -> Outgoing:
    f = emu.fleet
    volts = [int(Telemetry.voltage(emu)[i] * 1000)] + [65535] * 9
    rem = int(round(f.battery[i] * 100))
    return out(mavc.MAVLink_battery_status_message,
               0, mavc.MAV_BATTERY_FUNCTION_ALL, mavc.MAV_BATTERY_TYPE_LIPO, 32767, volts,
               1500 if f.armed[i] else 50, int((1 - f.battery[i]) * 3300), -1, rem, 0,
               (mavc.MAV_BATTERY_CHARGE_STATE_OK if rem > 15
                else mavc.MAV_BATTERY_CHARGE_STATE_CRITICAL))


def msg_gps_raw(emu: Emulator, i: int) -> Outgoing:
    t_us = int(emu.t * 1e6)
    if not emu.fleet.gps_ok[i]:
        t_nofix = t_us if emu.flavor.gps_time_without_fix() else 0
        return out(mavc.MAVLink_gps_raw_int_message, t_nofix, mavc.GPS_FIX_TYPE_NO_FIX, 0, 0, 0,
                   65535, 65535, 0, 0, 0)
    lat, lon, alt = emu.telemetry.geo(emu, i)
    v = emu.fleet.kin.vel_enu_m_s[i]
    gs = math.hypot(v[0], v[1])
    cog = int((math.degrees(math.atan2(v[0], v[1])) % 360) * 100) if gs > 0.1 else 0
    return out(mavc.MAVLink_gps_raw_int_message,
               t_us, emu.flavor.fix_type_ok, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
               70, 110, int(gs * 100), cog, 10, int(alt * 1000), 900, 1780, 400, 0)


def msg_global_pos(emu: Emulator, i: int) -> Outgoing | None:
    f = emu.fleet
    if not f.gps_ok[i]:
        if not emu.flavor.global_position_without_fix():
            return None  # no global position before the estimate has one
        return out(mavc.MAVLink_global_position_int_message, _boot_ms(emu), 0, 0, 0, 0, 0, 0, 0,
                   0)
    lat, lon, alt = emu.telemetry.geo(emu, i)
    p = f.kin.pos_enu_m[i]
    v = f.kin.vel_est_enu_m_s[i]
    rel = p[2] - f.home_enu_m[i, 2]
    if emu.cfg.faults.pos_noise_m > 0:
        nz = emu.faults.noise((3,))
        lat += nz[1] / 111_320.0
        lon += nz[0] / (111_320.0 * math.cos(math.radians(lat)))
        alt += nz[2]
        rel += nz[2]
    hdg = int((math.degrees(f.yaw_rad[i]) % 360) * 100)
    return out(mavc.MAVLink_global_position_int_message,
               _boot_ms(emu), int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int(rel * 1000),
               int(v[1] * 100), int(v[0] * 100), int(-v[2] * 100), hdg)


def msg_local_pos(emu: Emulator, i: int) -> Outgoing | None:
    if not emu.flavor.local_position_known(emu, i):
        return None
    pos, vel = emu.telemetry.local_ned(emu, i)
    return out(mavc.MAVLink_local_position_ned_message, _boot_ms(emu), *pos, *vel)


def attitude(emu: Emulator, i: int) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad) of vehicle ``i``, derived from its acceleration and yaw."""
    f = emu.fleet
    a = f.acc_enu_m_s2[i]
    yaw = float(f.yaw_rad[i])
    a_n, a_e = a[1], a[0]
    fwd = a_n * math.cos(yaw) + a_e * math.sin(yaw)
    right = -a_n * math.sin(yaw) + a_e * math.cos(yaw)
    g = 9.80665 + a[2]
    return math.atan2(right, g), -math.atan2(fwd, g), yaw


def msg_attitude(emu: Emulator, i: int) -> Outgoing:
    roll, pitch, yaw = attitude(emu, i)
    yaw_w = yaw if yaw <= math.pi else yaw - 2 * math.pi
    return out(mavc.MAVLink_attitude_message, _boot_ms(emu), roll, pitch, yaw_w, 0.0, 0.0, 0.0)


def msg_attitude_q(emu: Emulator, i: int) -> Outgoing:
    roll, pitch, yaw = attitude(emu, i)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
         cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
    return out(mavc.MAVLink_attitude_quaternion_message, _boot_ms(emu), *q, 0.0, 0.0, 0.0)


def msg_home(emu: Emulator, i: int) -> Outgoing | None:
    if not emu.flavor.home_known(emu, i):
        return None
    lat, lon, alt = Telemetry.home_geo(emu, i)
    d = emu.fleet.home_enu_m[i] - emu.start_enu_m[i]
    return out(mavc.MAVLink_home_position_message,
               int(lat * 1e7), int(lon * 1e7), int(alt * 1000), float(d[1]), float(d[0]),
               float(-d[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(emu.t * 1e6))


def msg_origin(emu: Emulator, i: int) -> Outgoing | None:
    if not emu.flavor.origin_known(emu, i):
        return None
    lat, lon, alt = emu.origin_geo[i]
    return out(mavc.MAVLink_gps_global_origin_message,
               int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int(emu.t * 1e6))


def msg_altitude(emu: Emulator, i: int) -> Outgoing:
    _, _, alt = emu.telemetry.geo(emu, i)
    p = emu.fleet.kin.pos_enu_m[i]
    rel = float(p[2] - emu.fleet.home_enu_m[i, 2])
    local = float(p[2] - emu.start_enu_m[i, 2])
    return out(mavc.MAVLink_altitude_message,
               int(emu.t * 1e6), float(alt), float(alt), local, rel, float("nan"), float(p[2]))


def msg_vfr_hud(emu: Emulator, i: int) -> Outgoing:
    f = emu.fleet
    v = f.kin.vel_est_enu_m_s[i]
    _, _, alt = emu.telemetry.geo(emu, i)
    gs = math.hypot(v[0], v[1])
    hdg = int(math.degrees(f.yaw_rad[i]) % 360)
    thr = 50 if f.armed[i] and not f.ground[i] else 0
    return out(mavc.MAVLink_vfr_hud_message, gs, gs, hdg, thr, float(alt), float(v[2]))


def msg_timesync(emu: Emulator, i: int) -> Outgoing:
    return out(mavc.MAVLink_timesync_message, 0, int(emu.t * 1e9))


def msg_system_time(emu: Emulator, i: int) -> Outgoing:
    return out(mavc.MAVLink_system_time_message, int(time.time() * 1e6), _boot_ms(emu))


def msg_autopilot_version(emu: Emulator, i: int) -> Outgoing:
    uid = int(emu.sysid[i]) + (int(emu.network[i]) << 16) + 0x5A17_0000_0000
    return out(mavc.MAVLink_autopilot_version_message,
               emu.flavor.capabilities, emu.flavor.flight_sw_version, 0, 0, 0,
               [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x0011, uid, [0] * 18)


_LPN = encoder(mavc.MAVLink_local_position_ned_message)


def batch_local_pos(emu: Emulator, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LOCAL_POSITION_NED of the vehicles ``idx`` at once: (the rows the flavour reports, their
    payload records); the same values as :func:`msg_local_pos`."""
    fl = emu.flavor
    if type(fl).local_position_known is not Flavor.local_position_known:
        known = [fl.local_position_known(emu, i) for i in idx.tolist()]
        idx = idx[np.array(known, dtype=bool)]
    pos, vel = emu.telemetry.local_ned_arrays(emu)
    rec = np.zeros(len(idx), dtype=_LPN.dtype)
    rec["f0"] = _boot_ms(emu)
    for k in range(3):
        rec[f"f{k + 1}"] = pos[idx, k]
        rec[f"f{k + 4}"] = vel[idx, k]
    return idx, rec


BatchBuilder = Callable[["Emulator", np.ndarray], tuple[np.ndarray, np.ndarray]]

BATCH: dict[str, BatchBuilder] = {"LOCAL_POSITION_NED": batch_local_pos}
"""Stream messages built for every due vehicle at once (``(rows, records)`` of the message's
:class:`~sitl.wire.Encoder` dtype), used when the frames need no signing, loss or latency."""

BUILDERS: dict[str, Builder] = {
    "HEARTBEAT": msg_heartbeat,
    "SYS_STATUS": msg_sys_status,
    "EXTENDED_SYS_STATE": msg_ext_sys_state,
    "BATTERY_STATUS": msg_battery,
    "GPS_RAW_INT": msg_gps_raw,
    "GLOBAL_POSITION_INT": msg_global_pos,
    "LOCAL_POSITION_NED": msg_local_pos,
    "ATTITUDE": msg_attitude,
    "ATTITUDE_QUATERNION": msg_attitude_q,
    "HOME_POSITION": msg_home,
    "GPS_GLOBAL_ORIGIN": msg_origin,
    "ALTITUDE": msg_altitude,
    "VFR_HUD": msg_vfr_hud,
    "TIMESYNC": msg_timesync,
    "SYSTEM_TIME": msg_system_time,
}
"""Stream message name -> builder (every name of :data:`sitl.config.STREAM_NAMES`)."""

ON_REQUEST: dict[int, Builder] = {
    int(getattr(mavc, f"MAVLINK_MSG_ID_{name}")): fn for name, fn in BUILDERS.items()
}
"""MAV_CMD_REQUEST_MESSAGE: message id -> builder."""
ON_REQUEST[mavc.MAVLINK_MSG_ID_AUTOPILOT_VERSION] = msg_autopilot_version
