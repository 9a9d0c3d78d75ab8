"""Many vehicles over MAVLink: routing by sysid, freshest state, frame offsets, commands.

A :class:`Fleet` reads every socket of every network in one loop (one ``selectors`` call), keeps
only the *freshest* state of each vehicle (no queue build-up: a tick reads everything waiting and
overwrites), and turns it into show-frame arrays and :class:`~showctl.vehicle_status.VehicleStatus`
snapshots. :class:`FleetBackend` implements :class:`showctl.sim.Backend` over it.

The vehicle-command protocol
----------------------------
The fly sequence commands vehicles only through the fleet's methods :meth:`Fleet.arm`,
:meth:`Fleet.disarm`, :meth:`Fleet.enter_offboard`, :meth:`Fleet.takeoff`, :meth:`Fleet.land`,
:meth:`Fleet.set_message_interval`, :meth:`Fleet.request_fallback_telemetry`,
:meth:`Fleet.send_setpoints` and :meth:`Fleet.send_leds`. Here each becomes the MAVLink messages
the vehicle's :class:`~showctl.link.autopilots.base.Autopilot` object builds;
:class:`showctl.link.mavsdk.MavsdkFleet` carries out the same protocol with MAVSDK's plugins.
Answers come back as each vehicle's ``acks`` (command id -> (MAV_RESULT, time)) and HEARTBEAT
state.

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
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.errors import ShowctlError, UsageError
from showctl.frames import GeoOrigin, ned_to_show
from showctl.link import messages as msgs
from showctl.link.autopilots import Autopilot, autopilot_for
from showctl.link.connection import (
    Network,
    RxBatch,
    packet_header,
    parse_signing_key,
    parse_tcp_spec,
    parse_udp_spec,
    payload_dtype,
)
from showctl.sim.backend import Setpoints
from showctl.vehicle_status import VehicleStatus

Key = tuple[int, int]
"""A vehicle's identity: (network index, sysid)."""

FloatArray = npt.NDArray[np.float64]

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

GCS_HEARTBEAT_PERIOD_S = 0.25
"""Period of fly's ground-station HEARTBEAT to a vehicle whose autopilot has
``fast_gcs_heartbeat`` (ArduCopter), s. ArduCopter's GCS failsafe counts only HEARTBEATs from the
ground station toward FS_GCS_TIMEOUT (3 s as fly sets it): at 1 Hz a 20 % lossy link drops all
three of a window for a vehicle with probability 0.2^3 every second, about eight spurious
failsafes in a 12-vehicle flight (measured: the vehicles returned during takeoff); at 4 Hz it
takes twelve in a row (0.2^12 = 4e-9). The others (PX4: its link-loss failsafe fly sets is the
setpoint stream's, COM_OF_LOSS_T) get one every :data:`GCS_HEARTBEAT_SLOW_EVERY` periods, 1 Hz:
at 4 Hz to 1000 PX4 vehicles the emulator's one core fell behind and no drone settled on its
start (1 Hz: completed, loop period p99 59 ms, idle machine)."""
GCS_HEARTBEAT_SLOW_EVERY = 4
"""Every this many HEARTBEAT periods the ground-station HEARTBEAT goes to every vehicle (1 Hz)."""
_OFFSET_PAIR_S = 0.3

_LPN_DTYPE = payload_dtype(mav.MAVLink_local_position_ned_message)
_ID_TABLES: dict[frozenset[int], np.ndarray] = {}


def _id_table(ids: set[int]) -> np.ndarray:
    """``(65536,)`` bool: message id in ``ids`` (cached per set)."""
    key = frozenset(ids)
    arr = _ID_TABLES.get(key)
    if arr is None:
        arr = np.zeros(1 << 16, dtype=bool)
        arr[[i for i in key if 0 <= i < (1 << 16)]] = True
        _ID_TABLES[key] = arr
    return arr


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
    autopilot
        Its :class:`~showctl.link.autopilots.base.Autopilot` (from the HEARTBEAT, or ``--flavor``).
    autopilot_id
        ``HEARTBEAT.autopilot`` as received (MAV_AUTOPILOT).
    """

    key: Key
    index: int
    autopilot: Autopilot
    autopilot_id: int = mav.MAV_AUTOPILOT_INVALID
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
    """Sequence-number gaps of authenticated packets from its pinned address (see
    :mod:`showctl.link.connection`); also :attr:`messages_lost`."""
    link_failures: int = 0
    """Times its link (TCP connection) closed or failed."""
    address_moves: int = 0
    """Times its pinned address moved (each one an ``on_address_moved`` call)."""
    signed: bool = False
    offset_samples: deque[tuple[float, float, float, float, float, float]] = field(
        default_factory=lambda: deque(maxlen=15)
    )
    offset_show_m: FloatArray | None = None
    offset_frozen: bool = False

    @property
    def sysid(self) -> int:
        return self.key[1]

    @property
    def messages_lost(self) -> int:
        """Packets lost on the way to us (sequence gaps of authenticated traffic only)."""
        return self.lost

    @property
    def armed(self) -> bool:
        """HEARTBEAT.base_mode has MAV_MODE_FLAG_SAFETY_ARMED."""
        return bool(self.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        return self.autopilot.mode_name(self.custom_mode)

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
        ``"auto"`` (autopilot object from HEARTBEAT.autopilot), ``"px4"`` or ``"ardupilot"``.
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
            net.batch_handler = self._handle_batch
            net.on_address_moved = lambda sid, old, new, net=net: self._moved(net, sid, old, new)
            net.on_link_closed = lambda ep, why, net=net: self._closed(net, ep, why)
            net.on_link_reopened = lambda ep, net=net: self._reopened(net, ep)
        cap = 64
        self.pos_ned_m = np.full((cap, 3), np.nan)
        self.vel_ned_m_s = np.zeros((cap, 3))
        self.pos_t_s = np.full(cap, -np.inf)
        self._vindex = {net.index: np.full(256, -1, dtype=np.int64) for net in self.networks}
        """network index -> sysid -> row of its vehicle (-1: none yet)."""
        self._vlist: list[Vehicle] = []
        """Vehicles by row."""
        self._offsets_version = 0
        self._rows_cache: tuple[Any, ...] | None = None
        self._last_hb_sent = -np.inf
        self._hb_count = 0
        """GCS HEARTBEAT rounds sent; every :data:`GCS_HEARTBEAT_SLOW_EVERY` th goes to all."""
        self.on_text: Callable[[Vehicle, StatusText], None] | None = None
        """Called for every STATUSTEXT (fly prints PreArm/Arm reasons)."""
        self.on_refusal: Callable[[Vehicle, int, int], None] | None = None
        """Called for every COMMAND_ACK that is not ACCEPTED / IN_PROGRESS (command, result)."""
        self.on_link: Callable[[LinkNote], None] | None = None
        """Called for every address move, closed and reopened link (fly turns them into
        events)."""
        self.on_param: Callable[[Network, int, Any, float], None] | None = None
        """Called for every authenticated PARAM_VALUE of a known vehicle's autopilot
        (network, sysid, message, time s); the fleet keeps no parameters itself."""
        self.link_notes: list[LinkNote] = []
        """Every such note so far (also when nobody listens)."""

    # --- receiving --------------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.0) -> int:
        """Read every socket dry (waiting up to ``timeout_s`` for the first packet).

        Returns the number of packets read. Also sends our GCS HEARTBEAT every
        :data:`GCS_HEARTBEAT_PERIOD_S`.
        """
        n = 0
        try:
            events = self._sel.select(timeout_s)
        except (OSError, ValueError):  # a socket closed under us: nothing to read this time
            events = []
        now = self.clock()  # after the wait: packets are stamped when they are read
        ready: dict[int, list[Any]] = {}
        for key, mask in events:
            net, ep = key.data
            if mask & selectors.EVENT_WRITE:
                ep.finish_connect(now)
                continue
            ready.setdefault(net.index, []).append(ep)
        for index, eps in ready.items():
            net = self.networks[index]
            n += net.receive_many(eps, self._handler(net, now), now)
        for net in self.networks:
            net.maintain(now)
        if now - self._last_hb_sent >= GCS_HEARTBEAT_PERIOD_S:
            every = self._hb_count % GCS_HEARTBEAT_SLOW_EVERY == 0
            self._hb_count += 1
            self._last_hb_sent = now
            hb = msgs.gcs_heartbeat()
            rec = np.array([tuple(getattr(hb, f) for f in hb.ordered_fieldnames)],
                           dtype=payload_dtype(type(hb)))  # fmt: skip
            by_net: dict[int, list[int]] = {}
            for (net_index, sysid), v in self.vehicles.items():
                if every or v.autopilot.fast_gcs_heartbeat:
                    by_net.setdefault(net_index, []).append(sysid)
            for net_index, sysids in by_net.items():  # the same bytes as one send each
                self.networks[net_index].send_records(
                    sysids, type(hb), np.repeat(rec, len(sysids))
                )
        return n

    def _handler(self, net: Network, now: float) -> Callable[[int, Any, bytearray], None]:
        def handle(sysid: int, msg: Any, raw: bytearray) -> None:
            self._handle(net, sysid, msg, raw, now)

        return handle

    def _note(self, note: LinkNote) -> None:
        self.link_notes.append(note)
        if self.on_link is not None:
            self.on_link(note)

    def _moved(self, net: Network, sysid: int, old: str, new: str) -> None:
        v = self.vehicles.get((net.index, sysid))
        name = f"sysid {sysid}" if net.index == 0 else f"net {net.index} sysid {sysid}"
        if v is not None:
            v.address_moves += 1
            v.seq_last.clear()  # a new link: its sequence numbers are its own
        self._note(LinkNote("moved", name, old, new))

    def _closed(self, net: Network, endpoint: str, reason: str) -> None:
        names = []
        for (n, sysid), v in self.vehicles.items():
            route = net.routes.get(sysid)
            if n != net.index or route is None:
                continue
            if f"{route[0].spec.kind} {route[0]}" == endpoint:
                v.link_failures += 1
                v.seq_last.clear()
                names.append(v.name())
        self._note(LinkNote("closed", ", ".join(names) or endpoint, endpoint, reason))

    def _reopened(self, net: Network, endpoint: str) -> None:
        self._last_hb_sent = -np.inf  # a HEARTBEAT at the next poll: the drop may have eaten one
        self._hb_count = 0  # to every vehicle
        self._note(LinkNote("reopened", endpoint, endpoint, ""))

    def flush_logs(self) -> None:
        """Flush every network's ``.tlog`` to the OS (safe in a signal handler)."""
        for net in self.networks:
            net.flush()

    def _vehicle(self, net: int, sysid: int) -> Vehicle:
        key = (net, sysid)
        v = self.vehicles.get(key)
        if v is None:
            idx = len(self.vehicles)
            if idx >= len(self.pos_t_s):
                self._grow()
            v = Vehicle(key, idx, autopilot_for(mav.MAV_AUTOPILOT_INVALID, self.flavor))
            self.vehicles[key] = v
            self._vlist.append(v)
            self._offsets_version += 1
            if net in self._vindex and 0 <= sysid < 256:
                self._vindex[net][sysid] = idx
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
        self._apply(net, v, msgid, msg, now)

    def _handle_batch(self, b: RxBatch, now: float) -> np.ndarray:
        """What :meth:`_handle` does, for the frames of a vector read (see
        :class:`~showctl.link.connection.RxBatch`): the frames of sysids that are vehicles
        already are consumed (returned True); the rest go through :meth:`_handle` one by one.

        Counts and sequence gaps per (vehicle, component) as :meth:`_handle` counts them, in
        order; LOCAL_POSITION_NED as arrays (each vehicle's last one in the read); every other
        decoded message through :meth:`_apply` in order. Within one read a vehicle's position is
        applied before its other messages (one tick's difference to a GLOBAL_POSITION_INT's pairing
        for the offsets, all stamped ``now`` as before)."""
        net = b.net
        vi = self._vindex[net.index][b.sysid]
        taken: np.ndarray = np.asarray(vi >= 0)
        k = np.flatnonzero(taken)
        if len(k) == 0:
            return taken
        vk, comp, seq = vi[k], b.compid[k], b.seq[k]
        g = vk * 256 + comp
        order = np.argsort(g, kind="stable")
        gs, ss = g[order], seq[order]
        edge = gs[1:] != gs[:-1]
        first = np.flatnonzero(np.r_[True, edge])
        last = np.flatnonzero(np.r_[edge, True])
        gap = np.zeros(len(gs), dtype=np.int64)
        gap[1:] = (ss[1:] - ss[:-1] - 1) & 0xFF
        gap[first] = 0
        gap[gap >= 128] = 0  # larger jumps are reboots or reordering, not loss
        lost = np.add.reduceat(gap, first)
        vl = self._vlist
        for gv, s0, s1, cnt, ls in zip(
            gs[first].tolist(), ss[first].tolist(), ss[last].tolist(),
            (last - first + 1).tolist(), lost.tolist(), strict=True,
        ):  # fmt: skip
            v = vl[gv >> 8]
            c = gv & 0xFF
            v.received += cnt
            prev = v.seq_last.get(c)
            if prev is not None:
                gp = (s0 - prev - 1) & 0xFF
                if gp < 128:
                    ls += gp
            if ls:
                v.lost += ls
            v.seq_last[c] = s1
        msgid = b.msgid[k]
        ids = net.decode_ids
        dec = np.ones(len(k), dtype=bool) if ids is None else _id_table(ids)[msgid]
        if not dec.any():
            return taken
        sg = b.signed[k] & dec
        if sg.any():
            for j in np.flatnonzero(sg).tolist():
                vl[int(vk[j])].signed = True
        auto = comp == mav.MAV_COMP_ID_AUTOPILOT1
        lpn = dec & auto & (msgid == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        if lpn.any():
            j = np.flatnonzero(lpn)
            last = np.full(len(self._vlist), -1, dtype=np.int64)
            np.maximum.at(last, vk[j], j)
            sel = last[last >= 0]  # each vehicle's last position in the read
            rec = b.payloads(k[sel], _LPN_DTYPE.itemsize).view(_LPN_DTYPE).reshape(-1)
            idx = vk[sel]
            self.pos_ned_m[idx] = np.stack([rec["x"], rec["y"], rec["z"]], axis=1)
            self.vel_ned_m_s[idx] = np.stack([rec["vx"], rec["vy"], rec["vz"]], axis=1)
            self.pos_t_s[idx] = now
            net.counters.decoded += len(j)
        rest = dec & ~lpn & (auto | (msgid == mav.MAVLINK_MSG_ID_STATUSTEXT))
        net.counters.decoded += int((dec & ~lpn & ~rest).sum())  # decoded, then not for us
        jr = np.flatnonzero(rest)
        if len(jr) == 0:
            return taken
        for j, mid, msg in zip(jr.tolist(), msgid[jr].tolist(), b.messages(k[jr]), strict=True):
            if msg is not None:
                self._apply(net, vl[int(vk[j])], mid, msg, now)
        return taken

    def _apply(self, net: Network, v: Vehicle, msgid: int, msg: Any, now: float) -> None:
        """A decoded message of vehicle ``v``'s autopilot (or its STATUSTEXT)."""
        sysid = v.sysid
        if msgid == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            i = v.index
            self.pos_ned_m[i] = (msg.x, msg.y, msg.z)
            self.vel_ned_m_s[i] = (msg.vx, msg.vy, msg.vz)
            self.pos_t_s[i] = now
        elif msgid == mav.MAVLINK_MSG_ID_HEARTBEAT:
            if msg.type == mav.MAV_TYPE_GCS:
                return
            if v.autopilot_id != msg.autopilot:
                v.autopilot_id = msg.autopilot
                v.autopilot = autopilot_for(msg.autopilot, self.flavor)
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
        elif msgid == mav.MAVLINK_MSG_ID_PARAM_VALUE:
            if self.on_param is not None:
                self.on_param(net, sysid, msg, now)

    # --- sending ----------------------------------------------------------------------------
    def send(self, key: Key, msg: Any) -> bool:
        """Send ``msg`` to one vehicle; False if it has never been heard."""
        return self.networks[key[0]].send(key[1], msg)

    def _send_all(self, key: Key, messages: Iterable[Any]) -> None:
        for m in messages:
            self.send(key, m)

    # --- the vehicle-command protocol (see the module docstring) ---------------------------
    def arm(self, key: Key) -> None:
        """Ask the vehicle to arm (never forced); the HEARTBEAT tells whether it did."""
        v = self.vehicles[key]
        self._send_all(key, v.autopilot.arm(v.sysid))

    def disarm(self, key: Key) -> None:
        """Ask the vehicle to disarm (refused in flight)."""
        v = self.vehicles[key]
        self._send_all(key, v.autopilot.disarm(v.sysid))

    def enter_offboard(self, key: Key) -> None:
        """Ask for the mode that follows setpoints (PX4 OFFBOARD, ArduCopter GUIDED)."""
        v = self.vehicles[key]
        self._send_all(key, v.autopilot.enter_offboard(v.sysid))

    def takeoff(self, key: Key, climb_m: float) -> None:
        """Start a commanded climb of ``climb_m`` (autopilots that take off by command)."""
        v = self.vehicles[key]
        self._send_all(key, v.autopilot.takeoff(v.sysid, climb_m))

    def land(self, key: Key, *, rtl: bool = False) -> None:
        """Land where it is, or return to launch (``rtl``)."""
        v = self.vehicles[key]
        self._send_all(key, v.autopilot.land(v.sysid, rtl=rtl))

    def set_message_interval(
        self, key: Key, message_id: int, rate_hz: float, *, confirmation: int = 0
    ) -> None:
        """SET_MESSAGE_INTERVAL (``rate_hz`` <= 0 switches the message off); acked as 511."""
        self.send(
            key, msgs.set_message_interval(key[1], message_id, rate_hz, confirmation=confirmation)
        )

    def request_fallback_telemetry(self, key: Key, loop_rate_hz: float) -> bool:
        """The autopilot's fallback stream request; False when it knows none."""
        v = self.vehicles[key]
        out = v.autopilot.telemetry_fallback(v.sysid, loop_rate_hz)
        self._send_all(key, out)
        return bool(out)

    def send_setpoints(
        self, keys: Sequence[Key], vel_ned_m_s: FloatArray, accel_ned_m_s2: FloatArray, kind: str
    ) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED per vehicle: ``(M, 3)`` NED velocity (m/s) and
        acceleration (m/s^2), ``kind`` a key of :data:`showctl.link.messages.SETPOINT_KINDS`."""
        self._send_setpoint_records(
            keys, msgs.SETPOINT_KINDS[kind], vel_ned_m_s, accel_ned_m_s2, None
        )

    def send_full_state(
        self,
        keys: Sequence[Key],
        pos_ned_m: FloatArray,
        vel_ned_m_s: FloatArray,
        accel_ned_m_s2: FloatArray,
    ) -> None:
        """One full-state SET_POSITION_TARGET_LOCAL_NED (type_mask 3072) per vehicle: ``(M, 3)``
        local NED position (m, each vehicle's own frame), velocity (m/s), acceleration (m/s^2)."""
        self._send_setpoint_records(
            keys, msgs.TYPE_MASK_POS_VEL_ACCEL, vel_ned_m_s, accel_ned_m_s2, pos_ned_m
        )

    def _send_setpoint_records(
        self,
        keys: Sequence[Key],
        mask: int,
        vel: FloatArray,
        acc: FloatArray,
        pos: FloatArray | None,
    ) -> None:
        """The messages of :func:`showctl.link.messages.position_target_local_ned`, packed per
        network in one go (:meth:`Network.send_records`: the same bytes)."""
        if not keys:
            return
        nets = np.fromiter((k[0] for k in keys), dtype=np.int64, count=len(keys))
        sysids = np.fromiter((k[1] for k in keys), dtype=np.int64, count=len(keys))
        for n in np.unique(nets).tolist():
            rows = np.flatnonzero(nets == n)
            net = self.networks[n]
            rec = msgs.setpoint_records(
                sysids[rows], net.setpoint_dtype, vel_ned_m_s=vel[rows],
                accel_ned_m_s2=acc[rows], pos_ned_m=None if pos is None else pos[rows],
                type_mask=mask,
            )  # fmt: skip
            net.send_records(sysids[rows].tolist(), msgs.SETPOINT_CLASS, rec)

    def send_leds(self, keys: Sequence[Key], rgb: npt.NDArray[np.int64]) -> None:
        """LED_CONTROL ``(M, 3)`` colours (0..255) to vehicles whose autopilot has RGB LEDs."""
        for k, key in enumerate(keys):
            if self.vehicles[key].autopilot.supports_led:
                self.send(key, msgs.led_control(key[1], rgb[k]))

    def describe_networks(self) -> list[str]:
        """One description per network (``udp:0.0.0.0:14540..14549``)."""
        return [net.describe() for net in self.networks]

    def signing_problems(self, *, final: bool = False) -> list[SigningProblem]:
        """Signing problems: vehicles that sign while we have no key (3 packets, or any with
        ``final``), and with ``final`` only, vehicles never heard whose packets fail the
        signature or are unsigned (anyone can send those, so they never end discovery early)."""
        out: list[SigningProblem] = []
        for net in self.networks:
            c = net.counters
            heard = {s for (n, s) in self.vehicles if n == net.index}
            if not final:
                for sysid, cnt in c.signed_without_key.items():
                    if cnt >= 3:
                        out.append(SigningProblem(net.index, sysid, "signed_without_key"))
                continue
            for sysid, cnt in c.bad_signature.items():
                if sysid not in heard and (cnt >= 3 or final):
                    out.append(SigningProblem(net.index, sysid, "bad_signature"))
            for sysid, cnt in c.unsigned_while_signing.items():
                if sysid not in heard and (cnt >= 3 or final):
                    out.append(SigningProblem(net.index, sysid, "unsigned"))
            for sysid, cnt in c.signed_without_key.items():
                if cnt >= 3 or final:
                    out.append(SigningProblem(net.index, sysid, "signed_without_key"))
        return out

    def address_of(self, key: Key) -> str | None:
        """The vehicle's pinned address in words (None: never heard, or not our socket)."""
        if not 0 <= key[0] < len(self.networks):
            return None
        return self.networks[key[0]].address_of(key[1])

    def link_up(self, key: Key) -> bool:
        """Whether the vehicle's pinned endpoint is connected (TCP; UDP always)."""
        if not 0 <= key[0] < len(self.networks):
            return True
        return self.networks[key[0]].endpoint_up(key[1])

    def duplicate_sysids(self, within_s: float = 2.0) -> list[tuple[Key, list[str]]]:
        """Vehicles whose sysid sent authenticated HEARTBEATs from a second address within the
        last ``within_s`` while its pinned address is live too: (key, every address in words)."""
        now = self.clock()
        out: list[tuple[Key, list[str]]] = []
        for net in self.networks:
            for sysid, claims in net.claims.items():
                others = sorted(a for a, t in claims.items() if now - t <= within_s)
                pinned = net.address_of(sysid)
                heard = net.route_heard_s.get(sysid, -np.inf)
                if others and pinned is not None and now - heard <= within_s:
                    out.append(((net.index, sysid), [pinned, *others]))
        return out

    # --- views ------------------------------------------------------------------------------
    def keys(self) -> list[Key]:
        """Vehicles heard so far, sorted by (network, sysid)."""
        return sorted(self.vehicles)

    def position_age_s(self, keys: Sequence[Key]) -> FloatArray:
        """``(N,)`` seconds since each vehicle's last LOCAL_POSITION_NED (inf if none)."""
        idx = np.array([self.vehicles[k].index for k in keys], dtype=int)
        age: FloatArray = self.clock() - self.pos_t_s[idx]
        return age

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
        self._offsets_version += 1

    def freeze_offsets(self, keys: Iterable[Key]) -> None:
        """Stop updating the offsets of ``keys`` (done at arming)."""
        for k in keys:
            self.vehicles[k].offset_frozen = True
        self._offsets_version += 1

    def _rows_and_offsets(self, keys: Sequence[Key]) -> tuple[np.ndarray, np.ndarray]:
        """Rows and show-frame offsets ``(N, 3)`` (NaN: none yet) of ``keys``, kept while the
        same list of keys is asked again and no offset or vehicle changed (every tick)."""
        c = self._rows_cache
        if c is not None and c[0] is keys and c[1] == len(keys) and c[2] == self._offsets_version:
            return c[3], c[4]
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
        self._rows_cache = (keys, len(keys), self._offsets_version, idx, off)
        return idx, off

    def show_states(
        self, keys: Sequence[Key], heading_deg: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Show-frame ``(pos_m (N,3), vel_m_s (N,3), age_s (N,))`` of ``keys``, freshest values.

        Rows without an offset or a position are NaN.
        """
        idx, off = self._rows_and_offsets(keys)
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
            autopilot=v.autopilot.name,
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
        """Packets received from vehicles."""
        return int(sum(v.received for v in self.vehicles.values()))

    def messages_sent(self) -> int:
        """Packets sent to vehicles."""
        return int(sum(n.counters.sent for n in self.networks))

    def close(self) -> None:
        """Close every network (sockets and tlogs)."""
        try:
            self._sel.close()
        except (OSError, ValueError):
            pass
        for net in self.networks:
            net.close()


@dataclass(frozen=True)
class LinkNote:
    """Something that happened to a link (the fleet's ``on_link``).

    Attributes
    ----------
    kind
        ``moved`` (a vehicle's pinned address moved), ``closed`` (a TCP connection closed or
        failed; reconnecting with backoff) or ``reopened``.
    who
        The vehicle(s) concerned in words (or the endpoint).
    old, new
        ``moved``: the old and new address; ``closed``: the endpoint and the reason;
        ``reopened``: the endpoint and an empty string.
    """

    kind: str
    who: str
    old: str
    new: str


@dataclass(frozen=True)
class SigningProblem:
    """A vehicle whose packets fail signing.

    Attributes
    ----------
    network, sysid
        Where it was heard.
    reason
        ``bad_signature`` (another key), ``unsigned`` (no signature while we have a key) or
        ``signed_without_key`` (it signs, we were given no key).
    """

    network: int
    sysid: int
    reason: str

    def text(self) -> str:
        """The problem in words, with what to do."""
        who = f"sysid {self.sysid} (network {self.network})"
        if self.reason == "bad_signature":
            return f"{who}: its packets fail the MAVLink 2 signature check: wrong --signing-key?"
        if self.reason == "unsigned":
            return (
                f"{who} sends unsigned packets but --signing-key was given: "
                "set up signing on the vehicle"
            )
        return f"{who} signs its packets (MAVLink 2 signing): give its key with --signing-key"


def open_fleet(
    *,
    udp: Sequence[str] = (),
    tcp: Sequence[str] = (),
    signing_key: str | None = None,
    log_dir: Path | None = None,
    flavor: str = "auto",
    clock: Callable[[], float] | None = None,
) -> Fleet:
    """Open the networks of ``--udp``/``--tcp`` specs as one :class:`Fleet`.

    Each ``--udp`` spec is one network; all ``--tcp`` endpoints together are one more. With
    ``log_dir`` each network writes ``network<i>.tlog`` there.
    """
    key = parse_signing_key(signing_key) if signing_key else None
    specs = [parse_udp_spec(s) for s in udp]
    tcp_eps = [e for s in tcp for e in parse_tcp_spec(s)]
    if tcp_eps:
        specs.append(tcp_eps)
    if not specs:
        raise UsageError("no vehicles to talk to: give --udp SPEC, --tcp HOST:PORT or --sitl")
    nets: list[Network] = []
    try:
        for i, eps in enumerate(specs):
            tlog = None if log_dir is None else Path(log_dir) / f"network{i}.tlog"
            nets.append(Network(i, eps, signing_key=key, tlog_path=tlog))
    except ShowctlError:
        for n in nets:
            n.close()
        raise
    if clock is None:
        return Fleet(nets, flavor=flavor)
    return Fleet(nets, flavor=flavor, clock=clock)


class FleetBackend:
    """The :class:`showctl.sim.Backend` protocol over a :class:`Fleet`.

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
        self._leds = np.array([self.fleet.vehicles[k].autopilot.supports_led for k in self.keys])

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
        """One setpoint per enabled drone (the fleet's :meth:`Fleet.send_setpoints`); LED colours
        where supported."""
        v_ned, a_ned = msgs.setpoints_to_ned(
            setpoints.vel_enu_m_s, setpoints.accel_enu_m_s2, self.heading_deg
        )
        on = np.flatnonzero(self.enabled)
        keys = [self.keys[k] for k in on.tolist()]
        self.fleet.send_setpoints(
            keys, np.nan_to_num(v_ned[on]), np.nan_to_num(a_ned[on]), self.kind
        )
        if setpoints.rgb is not None and self._leds.any():
            self.send_leds(np.asarray(setpoints.rgb))

    def send_leds(self, rgb: np.ndarray) -> None:
        """LED_CONTROL to LED-capable vehicles whose colour changed (or every ``led_period_s``)."""
        now = self.fleet.clock()
        rgb = rgb.astype(int)
        changed = (rgb != self._led_last).any(axis=1) | (now - self._led_t >= self.led_period_s)
        todo = np.flatnonzero(changed & self._leds & self.enabled)
        if len(todo):
            self.fleet.send_leds([self.keys[k] for k in todo.tolist()], rgb[todo])
            self._led_last[todo] = rgb[todo]
            self._led_t[todo] = now

    def hold(self) -> None:
        """Zero velocity and acceleration to every enabled drone (a fresh 'stop here')."""
        n = len(self.keys)
        self.send(Setpoints(np.zeros((n, 3)), np.zeros((n, 3)), None))
