"""Many vehicles over MAVLink: routing by sysid, freshest state, frame offsets, commands.

A :class:`Fleet` reads every socket of every network in one loop (one ``selectors`` call), keeps
only the *freshest* state of each vehicle (no queue build-up: a tick reads everything waiting and
overwrites), and turns it into show-frame arrays and :class:`~showctl.vehicle_status.VehicleStatus`
snapshots. :class:`FleetBackend` implements :class:`showctl.backend.Backend` over it.

Frames
------
Each vehicle's LOCAL_POSITION_NED is about its *own* local origin (its EKF origin, near where it
booted). Its offset into the show frame is measured on the ground, before arming, as the median over
recent samples of ``geodetic_to_show(GLOBAL_POSITION_INT) - ned_to_show(LOCAL_POSITION_NED)``
(each pair taken within 0.3 s), then frozen for the flight, so GPS noise never moves the
formation; positions map as ``pos_show = ned_to_show(pos_ned) + offset``, velocities and
accelerations rotate only. All conversions go through :mod:`showctl.frames`.
"""

from __future__ import annotations

import selectors
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.backend import Setpoints
from showctl.frames import GeoOrigin, ned_to_show
from showctl.link import messages as msgs
from showctl.link.autopilot import AutopilotStrategy, strategy_for
from showctl.link.connection import Network, packet_header
from showctl.vehicle_status import VehicleStatus

Key = tuple[int, int]
"""A vehicle's identity: (network index, sysid)."""

DECODE_IDS: set[int] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT,
    mav.MAVLINK_MSG_ID_SYS_STATUS,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    mav.MAVLINK_MSG_ID_HOME_POSITION,
    mav.MAVLINK_MSG_ID_COMMAND_ACK,
    mav.MAVLINK_MSG_ID_STATUSTEXT,
}
"""Messages the fleet decodes; others are counted and logged only."""

_OFFSET_PAIR_S = 0.3


@dataclass
class StatusText:
    """A STATUSTEXT as received: ``t_s`` (fleet clock), severity (MAV_SEVERITY), text."""

    t_s: float
    severity: int
    text: str


@dataclass
class Vehicle:
    """What the fleet knows of one vehicle (mutable; the hot arrays live in :class:`Fleet`).

    Attributes
    ----------
    key
        (network, sysid).
    index
        Row in the fleet's arrays.
    strategy
        Its autopilot strategy (from the first HEARTBEAT, or ``--flavor``).
    """

    key: Key
    index: int
    strategy: AutopilotStrategy
    autopilot: int = mav.MAV_AUTOPILOT_INVALID
    heartbeat_t_s: float = -np.inf
    custom_mode: int = 0
    base_mode: int = 0
    system_status: int = 0
    global_t_s: float = -np.inf
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    gps_fix_type: int | None = None
    battery_pct: float | None = None
    landed_state: int = mav.MAV_LANDED_STATE_UNDEFINED
    home: tuple[float, float, float] | None = None
    acks: dict[int, tuple[int, float]] = field(default_factory=dict)
    texts: deque[StatusText] = field(default_factory=lambda: deque(maxlen=64))
    seq_last: dict[int, int] = field(default_factory=dict)
    received: int = 0
    lost: int = 0
    signed: bool = False
    offset_samples: deque[tuple[float, float, float, float, float, float]] = field(
        default_factory=lambda: deque(maxlen=15)
    )
    offset_show_m: np.ndarray | None = None
    offset_frozen: bool = False

    @property
    def sysid(self) -> int:
        return self.key[1]

    @property
    def armed(self) -> bool:
        """HEARTBEAT.base_mode has MAV_MODE_FLAG_SAFETY_ARMED."""
        return bool(self.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        return self.strategy.mode_name(self.custom_mode)

    def name(self) -> str:
        """``sysid 3`` or ``net 1 sysid 3``."""
        net, sysid = self.key
        return f"sysid {sysid}" if net == 0 else f"net {net} sysid {sysid}"


class Fleet:
    """All vehicles heard on the given networks.

    Parameters
    ----------
    networks
        Open :class:`~showctl.link.connection.Network` objects (the fleet closes them).
    flavor
        ``"auto"`` (strategy from HEARTBEAT.autopilot), ``"px4"`` or ``"ardupilot"``.
    clock
        Monotonic clock, s (injectable).
    """

    def __init__(
        self,
        networks: Sequence[Network],
        *,
        flavor: str = "auto",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.networks = list(networks)
        self.flavor = flavor
        self.clock = clock
        self.vehicles: dict[Key, Vehicle] = {}
        self._sel = selectors.DefaultSelector()
        for net in self.networks:
            if net.decode_ids is None:
                net.decode_ids = DECODE_IDS
            net.register(self._sel)
        cap = 64
        self.pos_ned_m = np.full((cap, 3), np.nan)
        self.vel_ned_m_s = np.zeros((cap, 3))
        self.pos_t_s = np.full(cap, -np.inf)
        self._last_hb_sent = -np.inf
        self.on_text: Callable[[Vehicle, StatusText], None] | None = None
        """Called for every STATUSTEXT (fly prints PreArm/Arm reasons)."""
        self.on_refusal: Callable[[Vehicle, int, int], None] | None = None
        """Called for every COMMAND_ACK that is not ACCEPTED / IN_PROGRESS (command, result)."""

    # --- receiving --------------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.0) -> int:
        """Read every socket dry (waiting up to ``timeout_s`` for the first packet).

        Returns the number of packets read. Also sends our 1 Hz GCS HEARTBEAT.
        """
        n = 0
        events = self._sel.select(timeout_s)
        now = self.clock()  # after the wait: packets are stamped when they are read
        for key, _ in events:
            net, ep = key.data
            before = net.counters.packets
            net.receive(ep, lambda s, m, raw, net=net: self._handle(net, s, m, raw, now), now)
            n += net.counters.packets - before
        if now - self._last_hb_sent >= 1.0:
            self._last_hb_sent = now
            hb = msgs.gcs_heartbeat()
            for v in self.vehicles.values():
                self.send(v.key, hb)
        return n

    def _vehicle(self, net: int, sysid: int) -> Vehicle:
        key = (net, sysid)
        v = self.vehicles.get(key)
        if v is None:
            idx = len(self.vehicles)
            if idx >= len(self.pos_t_s):
                self._grow()
            v = Vehicle(key, idx, strategy_for(mav.MAV_AUTOPILOT_INVALID, self.flavor))
            self.vehicles[key] = v
        return v

    def _grow(self) -> None:
        cap = 2 * len(self.pos_t_s)
        pos = np.full((cap, 3), np.nan)
        vel = np.zeros((cap, 3))
        t = np.full(cap, -np.inf)
        m = len(self.pos_t_s)
        pos[:m], vel[:m], t[:m] = self.pos_ned_m, self.vel_ned_m_s, self.pos_t_s
        self.pos_ned_m, self.vel_ned_m_s, self.pos_t_s = pos, vel, t

    def _handle(self, net: Network, sysid: int, msg: Any, raw: bytearray, now: float) -> None:
        _, compid, msgid, seq, signed = packet_header(raw)
        key = (net.index, sysid)
        v = self.vehicles.get(key)
        if v is None:
            if msg is None or msgid != mav.MAVLINK_MSG_ID_HEARTBEAT:
                return  # vehicles are created by a valid HEARTBEAT
            if msg.type == mav.MAV_TYPE_GCS or msg.autopilot == mav.MAV_AUTOPILOT_INVALID:
                return  # another ground station or a companion, not a vehicle
            v = self._vehicle(net.index, sysid)
        v.received += 1
        last = v.seq_last.get(compid)
        if last is not None:
            gap = (seq - last - 1) & 0xFF
            if gap < 128:  # larger jumps are reboots or reordering, not loss
                v.lost += gap
        v.seq_last[compid] = seq
        if msg is None:
            return
        v.signed = v.signed or signed
        if compid != mav.MAV_COMP_ID_AUTOPILOT1 and msgid != mav.MAVLINK_MSG_ID_STATUSTEXT:
            return
        if msgid == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            i = v.index
            self.pos_ned_m[i] = (msg.x, msg.y, msg.z)
            self.vel_ned_m_s[i] = (msg.vx, msg.vy, msg.vz)
            self.pos_t_s[i] = now
        elif msgid == mav.MAVLINK_MSG_ID_HEARTBEAT:
            if msg.type == mav.MAV_TYPE_GCS:
                return
            if v.autopilot != msg.autopilot:
                v.autopilot = msg.autopilot
                v.strategy = strategy_for(msg.autopilot, self.flavor)
            v.heartbeat_t_s = now
            v.custom_mode = msg.custom_mode
            v.base_mode = msg.base_mode
            v.system_status = msg.system_status
        elif msgid == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            if msg.lat == 0 and msg.lon == 0:
                return  # ArduPilot sends zeros until it has a position
            v.global_t_s = now
            v.lat_deg, v.lon_deg, v.alt_m = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
            if not v.offset_frozen and now - self.pos_t_s[v.index] < _OFFSET_PAIR_S:
                p = self.pos_ned_m[v.index]
                v.offset_samples.append(
                    (v.lat_deg, v.lon_deg, v.alt_m, float(p[0]), float(p[1]), float(p[2]))
                )
        elif msgid == mav.MAVLINK_MSG_ID_COMMAND_ACK:
            v.acks[msg.command] = (msg.result, now)
            if self.on_refusal is not None and msg.result not in (
                mav.MAV_RESULT_ACCEPTED,
                mav.MAV_RESULT_IN_PROGRESS,
            ):
                self.on_refusal(v, int(msg.command), int(msg.result))
        elif msgid == mav.MAVLINK_MSG_ID_STATUSTEXT:
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            st = StatusText(now, msg.severity, text.rstrip("\x00"))
            v.texts.append(st)
            if self.on_text is not None:
                self.on_text(v, st)
        elif msgid == mav.MAVLINK_MSG_ID_GPS_RAW_INT:
            v.gps_fix_type = msg.fix_type
        elif msgid == mav.MAVLINK_MSG_ID_SYS_STATUS:
            if msg.battery_remaining >= 0:
                v.battery_pct = float(msg.battery_remaining)
        elif msgid == mav.MAVLINK_MSG_ID_BATTERY_STATUS:
            if msg.battery_remaining >= 0 and msg.id == 0:
                v.battery_pct = float(msg.battery_remaining)
        elif msgid == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            v.landed_state = msg.landed_state
        elif msgid == mav.MAVLINK_MSG_ID_HOME_POSITION:
            v.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)

    # --- sending ----------------------------------------------------------------------------
    def send(self, key: Key, msg: Any) -> bool:
        """Send ``msg`` to one vehicle; False if it has never been heard."""
        return self.networks[key[0]].send(key[1], msg)

    def network_of(self, key: Key) -> Network:
        return self.networks[key[0]]

    # --- views ------------------------------------------------------------------------------
    def keys(self) -> list[Key]:
        """Vehicles heard so far, sorted by (network, sysid)."""
        return sorted(self.vehicles)

    def position_age_s(self, keys: Sequence[Key]) -> np.ndarray:
        """``(N,)`` seconds since each vehicle's last LOCAL_POSITION_NED (inf if none)."""
        idx = np.array([self.vehicles[k].index for k in keys], dtype=int)
        return self.clock() - self.pos_t_s[idx]

    def heartbeat_age_s(self, key: Key) -> float:
        return self.clock() - self.vehicles[key].heartbeat_t_s

    def geodetic(self, key: Key) -> tuple[float, float, float] | None:
        """Last GLOBAL_POSITION_INT (lat_deg, lon_deg, alt_m AMSL), or None."""
        v = self.vehicles[key]
        if not np.isfinite(v.global_t_s):
            return None
        return v.lat_deg, v.lon_deg, v.alt_m

    def update_offsets(self, origin: GeoOrigin) -> None:
        """Measure each not-yet-frozen vehicle's local-NED -> show offset (see module doc).

        One vectorised geodetic conversion for all vehicles' samples.
        """
        todo = [v for v in self.vehicles.values() if not v.offset_frozen and v.offset_samples]
        if not todo:
            return
        counts = [len(v.offset_samples) for v in todo]
        s = np.array([row for v in todo for row in v.offset_samples], dtype=float)
        geo_show = origin.geodetic_to_show(s[:, 0], s[:, 1], s[:, 2])
        diff = geo_show - ned_to_show(s[:, 3:6], origin.heading_deg)
        start = 0
        for v, c in zip(todo, counts, strict=True):
            v.offset_show_m = np.median(diff[start : start + c], axis=0)
            start += c

    def freeze_offsets(self, keys: Iterable[Key]) -> None:
        """Stop updating the offsets of ``keys`` (done at arming)."""
        for k in keys:
            self.vehicles[k].offset_frozen = True

    def show_states(
        self, keys: Sequence[Key], heading_deg: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Show-frame ``(pos_m (N,3), vel_m_s (N,3), age_s (N,))`` of ``keys``, freshest values.

        Rows without an offset or a position are NaN.
        """
        idx = np.array([self.vehicles[k].index for k in keys], dtype=int)
        off = np.array(
            [
                self.vehicles[k].offset_show_m
                if self.vehicles[k].offset_show_m is not None
                else (np.nan, np.nan, np.nan)
                for k in keys
            ],
            dtype=float,
        ).reshape(-1, 3)
        pos = ned_to_show(self.pos_ned_m[idx], heading_deg) + off
        vel = ned_to_show(self.vel_ned_m_s[idx], heading_deg)
        return pos, vel, self.clock() - self.pos_t_s[idx]

    def status(
        self, key: Key, origin: GeoOrigin | None, pos_show_m: np.ndarray | None = None
    ) -> VehicleStatus:
        """A :class:`VehicleStatus` snapshot of one vehicle.

        ``pos_show_m`` from the local position and offset when known, else from the last
        GLOBAL_POSITION_INT against ``origin``.
        """
        v = self.vehicles[key]
        now = self.clock()
        heading = origin.heading_deg if origin is not None else 0.0
        i = v.index
        vel = ned_to_show(self.vel_ned_m_s[i], heading) if np.isfinite(self.pos_t_s[i]) else None
        pos = pos_show_m
        if pos is None and v.offset_show_m is not None and np.isfinite(self.pos_t_s[i]):
            pos = ned_to_show(self.pos_ned_m[i], heading) + v.offset_show_m
        if pos is None and origin is not None and np.isfinite(v.global_t_s):
            pos = origin.geodetic_to_show(v.lat_deg, v.lon_deg, v.alt_m)
        landed = v.landed_state in (mav.MAV_LANDED_STATE_ON_GROUND, mav.MAV_LANDED_STATE_UNDEFINED)
        if v.landed_state == mav.MAV_LANDED_STATE_UNDEFINED:
            landed = not v.armed
        return VehicleStatus(
            sysid=v.sysid,
            network=v.key[0],
            autopilot=v.strategy.name,
            heartbeat_age_s=now - v.heartbeat_t_s,
            position_age_s=min(now - self.pos_t_s[i], now - v.global_t_s),
            gps_fix_type=v.gps_fix_type,
            battery_pct=v.battery_pct,
            armed=v.armed,
            mode=v.mode,
            pos_show_m=None if pos is None else np.asarray(pos, float),
            vel_show_m_s=vel,
            landed=landed,
        )

    def messages_lost(self) -> int:
        """Sequence-number gaps over all vehicles (packets lost on the way to us)."""
        return int(sum(v.lost for v in self.vehicles.values()))

    def messages_received(self) -> int:
        return int(sum(v.received for v in self.vehicles.values()))

    def close(self) -> None:
        """Close every network (sockets and tlogs)."""
        try:
            self._sel.close()
        except (OSError, ValueError):
            pass
        for net in self.networks:
            net.close()


class FleetBackend:
    """The :class:`showctl.backend.Backend` protocol over a :class:`Fleet`.

    Parameters
    ----------
    fleet
        The fleet.
    keys
        Vehicle of each show drone, in drone order (length N).
    heading_deg
        The show origin's heading (for rotating vectors).
    kind
        ``--setpoint`` choice (a key of :data:`showctl.link.messages.SETPOINT_KINDS`).
    stale_s, predict_cap_s
        A position older than ``stale_s`` is predicted forward with its last velocity for at
        most ``predict_cap_s`` (then held): avoidance keeps a margin around where it probably is.
    """

    def __init__(
        self,
        fleet: Fleet,
        keys: Sequence[Key],
        heading_deg: float,
        *,
        kind: str = "velocity+accel",
        stale_s: float = 0.5,
        predict_cap_s: float = 2.0,
        led_period_s: float = 1.0,
    ) -> None:
        self.fleet = fleet
        self.keys = list(keys)
        self.heading_deg = heading_deg
        self.kind = kind
        self.type_mask = msgs.SETPOINT_KINDS[kind]
        self.stale_s = stale_s
        self.predict_cap_s = predict_cap_s
        self.led_period_s = led_period_s
        n = len(self.keys)
        self.enabled = np.ones(n, dtype=bool)
        """Drones that receive setpoints (fly clears it for landing vehicles)."""
        self.age_s = np.zeros(n)
        self._led_last = np.full((n, 3), -1, dtype=int)
        self._led_t = np.full(n, -np.inf)
        self._leds = np.array([self.fleet.vehicles[k].strategy.supports_led for k in self.keys])
        self._rot = None

    def states(self) -> tuple[np.ndarray, np.ndarray]:
        """Show-frame ``(pos_m, vel_m_s)`` (N, 3); stale rows predicted forward (see class doc)."""
        pos, vel, age = self.fleet.show_states(self.keys, self.heading_deg)
        self.age_s = age
        stale = age > self.stale_s
        if stale.any():
            dt = np.clip(age - self.stale_s, 0.0, self.predict_cap_s)[:, None]
            pos = np.where(stale[:, None], pos + vel * dt, pos)
        return pos, vel

    def send(self, setpoints: Setpoints) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED per enabled drone; LED_CONTROL where supported."""
        v_ned, a_ned = msgs.setpoints_to_ned(
            setpoints.vel_enu_m_s, setpoints.accel_enu_m_s2, self.heading_deg
        )
        v_ned = np.nan_to_num(v_ned)
        a_ned = np.nan_to_num(a_ned)
        fleet = self.fleet
        mask = self.type_mask
        vl = v_ned.tolist()
        al = a_ned.tolist()
        for k, key in enumerate(self.keys):
            if not self.enabled[k]:
                continue
            fleet.send(
                key,
                msgs.position_target_local_ned(
                    key[1], vel_ned_m_s=vl[k], accel_ned_m_s2=al[k], type_mask=mask
                ),
            )
        if setpoints.rgb is not None and self._leds.any():
            self.send_leds(np.asarray(setpoints.rgb))

    def send_leds(self, rgb: np.ndarray) -> None:
        """LED_CONTROL to LED-capable vehicles whose colour changed (or every ``led_period_s``)."""
        now = self.fleet.clock()
        rgb = rgb.astype(int)
        changed = (rgb != self._led_last).any(axis=1) | (now - self._led_t >= self.led_period_s)
        for k in np.flatnonzero(changed & self._leds & self.enabled):
            key = self.keys[k]
            self.fleet.send(key, msgs.led_control(key[1], rgb[k]))
            self._led_last[k] = rgb[k]
            self._led_t[k] = now

    def hold(self) -> None:
        """Zero velocity and acceleration to every enabled drone (a fresh 'stop here')."""
        n = len(self.keys)
        self.send(Setpoints(np.zeros((n, 3)), np.zeros((n, 3)), None))
