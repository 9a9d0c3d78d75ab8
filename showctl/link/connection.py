"""MAVLink transports: UDP listen ports, UDP shared networks, TCP clients; signing; .tlog files.

The only module of showctl that opens sockets. A :class:`Network` is one MAVLink system-id space
(sysids 1..250): one or more endpoints (UDP sockets we listen on, or TCP connections we make), one
outgoing packer (sequence numbers, MAVLink 2 signing) and one ``.tlog``. Vehicles are told apart by
the sysid in each packet's header; a reply goes back to the vehicle's *pinned* address.

Authenticated routing
---------------------
A packet changes nothing (route, telemetry, vehicle state, counters other than the raw ones)
until it has passed the checks of :meth:`Network.authenticate`: a whole frame of a message this
dialect knows, the CRC (with the message's CRC_EXTRA), and with a key the MAVLink 2 signature
(pymavlink's own check, with its replay window on the signing timestamp; the signature is compared
before pymavlink's check so a forged packet cannot move a stream's timestamp). A sysid's address
is pinned by its first authenticated HEARTBEAT (other packets of a sysid not yet pinned are
dropped). It moves only on authenticated traffic from that sysid: at once with a valid
signature; without signing only by a HEARTBEAT once the pinned address has been silent for
:data:`MOVE_AFTER_SILENT_S` (so a forger cannot take a live vehicle). Every move is counted and
reported (``Network.on_address_moved``). Packets from another address that do not move the route
are counted per sysid (``LinkCounters.foreign``) and dropped.

Link failures
-------------
No link error leaves :meth:`Network.receive` or :meth:`Network.send`: a closed or failed TCP
connection marks its endpoint down (``on_link_closed``), packets to it are dropped, and
:meth:`Network.maintain` reconnects it with exponential backoff (non-blocking;
``on_link_reopened``).

Specs (the ``--udp`` / ``--tcp`` options of ``showctl fly``)
-----------------------------------------------------------
* ``14540-14549``: UDP ports listened on at every interface, one vehicle per port, PX4-SITL style
  (instance i sends to 14540 + i). ``127.0.0.1:14540-14549`` listens on loopback only.
* ``HOST:PORT``: one UDP port (at HOST) shared by many vehicles, told apart by sysid.
* ``--tcp HOST:PORT[,HOST:PORT...]``: TCP connections to ArduPilot SITL (5760 + 10 i).

Each ``--udp`` spec is a network; all ``--tcp`` endpoints together form one network.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import math
import os
import selectors
import socket
import struct
import time
from collections import namedtuple
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav
from pymavlink.generator.mavcrc import x25crc

from showctl.errors import LinkError, UsageError
from showctl.link import batch as mb
from showctl.link.messages import GCS_COMPID, GCS_SYSID

_MAGIC_V1 = 0xFE
_MAGIC_V2 = 0xFD
_SIGNED = mav.MAVLINK_IFLAG_SIGNED
_RCVBUF = 4 * 1024 * 1024
_TLOG_HEADER = struct.Struct(">Q")
_SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z
_SIG_LEN = mav.MAVLINK_SIGNATURE_BLOCK_LEN

_mcrf4xx: Any
try:  # the C CRC-16/MCRF4XX (MAVLink's X.25 CRC) pymavlink itself uses when installed
    import fastcrc

    _mcrf4xx = fastcrc.crc16.mcrf4xx
except ImportError:  # pragma: no cover - pymavlink's pure-Python CRC instead
    _mcrf4xx = None
_CRC_EXTRA: dict[int, bytes] = {
    int(i): bytes([int(c.crc_extra)]) for i, c in mav.mavlink_map.items()
}
_LPN_ID = mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_LPN = mav.MAVLink_local_position_ned_message.unpacker
_LPN_PAD = bytes(_LPN.size)


class StructMessage:
    """A message decoded with ``struct`` from its wire layout: the fields as attributes (as
    pymavlink's object has them) and ``get_type()``; for messages without arrays or text."""

    __slots__ = ("_type", "__dict__")

    def __init__(self, mtype: str, fields: dict[str, Any]) -> None:
        self._type = mtype
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self._type


def _struct_decoders() -> dict[int, tuple[struct.Struct, tuple[str, ...], str]]:
    """Message id -> (unpacker, field names in wire order, type name) of the telemetry fly reads
    every second from every vehicle (no array or char fields, so ``struct`` gives pymavlink's
    values)."""
    out = {}
    for cls in (
        mav.MAVLink_heartbeat_message, mav.MAVLink_global_position_int_message,
        mav.MAVLink_sys_status_message, mav.MAVLink_extended_sys_state_message,
        mav.MAVLink_gps_raw_int_message, mav.MAVLink_command_ack_message,
    ):  # fmt: skip
        assert not any(cls.array_lengths) and "char" not in cls.fieldtypes
        out[int(cls.id)] = (cls.unpacker, tuple(cls.ordered_fieldnames), cls.msgname)
    return out


_STRUCT_DECODE = _struct_decoders()


def _record_types() -> dict[int, tuple[struct.Struct, Any]]:
    """Message id -> (payload unpacker, named tuple class with ``get_type()``) of the messages of
    :data:`_STRUCT_DECODE`: the vector path's decoded messages (``struct``'s values, which are
    pymavlink's)."""
    out: dict[int, tuple[struct.Struct, Any]] = {}
    for mid in _STRUCT_DECODE:
        cls = mav.mavlink_map[mid]
        base = namedtuple(cls.msgname.title().replace("_", ""), cls.ordered_fieldnames)  # type: ignore[misc]  # noqa: PYI024
        name = cls.msgname
        nt = type(base.__name__, (base,), {"__slots__": (), "get_type": lambda self, n=name: n})
        out[mid] = (cls.unpacker, nt)
    return out


_RECORD_TYPES = _record_types()
_RECORD_WIDTH = max(u.size for u, _ in _RECORD_TYPES.values())


def record_types() -> dict[int, tuple[struct.Struct, Any]]:
    """Message id -> (unpacker, named tuple class) decoded from the receive buffer by the vector
    path (the telemetry fly reads every second)."""
    return _RECORD_TYPES


class LocalPositionNed(NamedTuple):
    """LOCAL_POSITION_NED decoded with ``struct`` (the fields fly reads; m, m/s, local NED)."""

    time_boot_ms: int
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float


MOVE_AFTER_SILENT_S = 1.0
"""Without signing, a sysid's address moves only after its pinned one was silent this long, s."""
TLOG_FLUSH_S = 1.0
"""The ``.tlog`` is flushed to the OS at least this often (and on close / :meth:`flush`), s."""
RECONNECT_FIRST_S = 0.2
RECONNECT_MAX_S = 5.0
"""TCP reconnect backoff: first retry after this, doubling up to the max, s."""


@dataclass(frozen=True)
class EndpointSpec:
    """One socket to open.

    Attributes
    ----------
    kind
        ``"udp"`` (we bind and listen) or ``"tcp"`` (we connect).
    host, port
        Address to bind (UDP) or connect to (TCP).
    """

    kind: str
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.kind}:{self.host}:{self.port}"


def _port(text: str, spec: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise UsageError(f"bad port {text!r} in {spec!r}: expected an integer 1..65535") from None
    if not 1 <= port <= 65535:
        raise UsageError(f"bad port {port} in {spec!r}: expected 1..65535")
    return port


def parse_udp_spec(spec: str) -> list[EndpointSpec]:
    """Parse one ``--udp`` SPEC into its endpoints (one network).

    ``14540``, ``14540-14549`` (all interfaces), ``HOST:14540-14549`` or ``HOST:PORT``.
    """
    text = spec.strip()
    host = "0.0.0.0"
    if ":" in text:
        host, _, text = text.rpartition(":")
        if not host:
            raise UsageError(f"bad --udp {spec!r}: expected PORT, PORT-PORT or HOST:PORT")
    if "-" in text:
        lo_s, _, hi_s = text.partition("-")
        lo, hi = _port(lo_s, spec), _port(hi_s, spec)
        if hi < lo:
            raise UsageError(f"bad --udp {spec!r}: port range {lo}-{hi} is empty")
        if hi - lo >= 1024:
            raise UsageError(f"bad --udp {spec!r}: at most 1024 ports per range")
        return [EndpointSpec("udp", host, p) for p in range(lo, hi + 1)]
    return [EndpointSpec("udp", host, _port(text, spec))]


def parse_tcp_spec(spec: str) -> list[EndpointSpec]:
    """Parse ``--tcp HOST:PORT[,HOST:PORT...]``."""
    out = []
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        host, sep, port = part.rpartition(":")
        if not sep or not host:
            raise UsageError(f"bad --tcp {part!r}: expected HOST:PORT (e.g. 127.0.0.1:5760)")
        out.append(EndpointSpec("tcp", host, _port(port, spec)))
    if not out:
        raise UsageError(f"bad --tcp {spec!r}: expected HOST:PORT[,HOST:PORT...]")
    return out


def parse_signing_key(hex_key: str) -> bytes:
    """A ``--signing-key`` (64 hex digits = 32 bytes) as bytes."""
    try:
        key = bytes.fromhex(hex_key.strip())
    except ValueError:
        raise UsageError("bad --signing-key: expected 64 hexadecimal digits (32 bytes)") from None
    if len(key) != 32:
        raise UsageError(f"bad --signing-key: expected 32 bytes (64 hex digits), got {len(key)}")
    return key


def signing_timestamp(now_s: float | None = None) -> int:
    """MAVLink 2 signing timestamp: 10 us units since 2015-01-01 (wall clock)."""
    t = time.time() if now_s is None else now_s
    return int(max(t - _SIGNING_EPOCH_S, 0.0) * 100_000)


class TlogWriter:
    """A ``.tlog``: per packet an 8-byte big-endian microsecond wall-clock time, then the packet.

    Readable by ``pymavlink.mavutil.mavlink_connection(path)``, mavlogdump and MAVExplorer.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: BinaryIO | None = open(self.path, "wb", buffering=1 << 20)  # noqa: SIM115
        self._flushed_s = time.monotonic()

    def write(self, packet: bytes | bytearray, t_s: float | None = None) -> None:
        """Append one raw packet stamped ``t_s`` (wall clock, s; now if None); flushed to the
        OS every :data:`TLOG_FLUSH_S` so a killed process leaves all but the last second."""
        if self._f is None:
            return
        t_us = int((time.time() if t_s is None else t_s) * 1e6)
        self._f.write(_TLOG_HEADER.pack(t_us) + packet)
        if time.monotonic() - self._flushed_s >= TLOG_FLUSH_S:
            self.flush()

    def flush(self) -> None:
        """Hand what is buffered to the OS (survives the death of this process)."""
        if self._f is not None:
            try:
                self._f.flush()
            except OSError:
                pass
            self._flushed_s = time.monotonic()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._f is not None:
            self._f.close()
            self._f = None


def split_packets(buf: bytearray) -> tuple[list[bytearray], int]:
    """Frame MAVLink v1/v2 packets at the start of ``buf``.

    Returns
    -------
    packets, consumed
        Whole packets found, and how many bytes of ``buf`` they (and any garbage skipped between
        them) used. An incomplete packet at the end is left for the next call.
    """
    out: list[bytearray] = []
    i = 0
    n = len(buf)
    while i < n:
        magic = buf[i]
        if magic == _MAGIC_V2:
            if i + 3 > n:
                break
            total = 12 + buf[i + 1] + (13 if buf[i + 2] & _SIGNED else 0)
        elif magic == _MAGIC_V1:
            if i + 2 > n:
                break
            total = 8 + buf[i + 1]
        else:
            i += 1  # resynchronise on the next magic byte
            continue
        if i + total > n:
            break
        out.append(buf[i : i + total])
        i += total
    return out, i


def payload_dtype(cls: Any) -> np.dtype[Any]:
    """The structured dtype of the untruncated payload of a pymavlink message class without
    array fields (wire order, little-endian), fields named as ``cls.ordered_fieldnames``."""
    import re

    codes = {"B": "u1", "b": "i1", "H": "u2", "h": "i2", "I": "u4", "i": "i4", "Q": "u8",
             "q": "i8", "f": "f4", "d": "f8"}  # fmt: skip
    fmt = cls.unpacker.format
    fmt = fmt if isinstance(fmt, str) else fmt.decode()
    found = re.findall(r"(\d*)([a-zA-Z])", fmt.lstrip("<"))
    items = [c for n, c in found for _ in range(int(n or 1))]
    if any(cls.array_lengths) or len(items) != len(cls.ordered_fieldnames):
        raise ValueError(f"{cls.__name__}: only messages without array fields")
    names = cls.ordered_fieldnames
    return np.dtype([(f, "<" + codes[c]) for f, c in zip(names, items, strict=True)])


def frame_array(
    cls: Any, records: np.ndarray, seq: np.ndarray, src_system: int, src_component: int
) -> tuple[np.ndarray, np.ndarray]:
    """Unsigned MAVLink 2 frames of message ``cls`` from one sender, as one array: ``records``
    the ``(M,)`` payloads (:func:`payload_dtype`), ``seq`` each frame's sequence number.

    Returns
    -------
    frames, lengths
        ``(M, 12 + width)`` uint8, frame ``k`` in ``frames[k, :lengths[k]]``: the bytes
        pymavlink's ``pack`` gives (trailing zero bytes of each payload trimmed, the CRC with
        CRC_EXTRA by :func:`showctl.link.batch.crc_rows`)."""
    m = len(records)
    body = np.ascontiguousarray(records).view(np.uint8).reshape(m, -1)
    width = body.shape[1]
    nz = body != 0
    length = width - np.argmax(nz[:, ::-1], axis=1)
    length[~nz.any(axis=1)] = 1  # an all-zero payload keeps one byte
    full = np.zeros((m, 12 + width), dtype=np.uint8)
    msg_id = int(cls.id)
    full[:, 0] = _MAGIC_V2
    full[:, 1] = length
    full[:, 4] = seq
    full[:, 5] = src_system
    full[:, 6] = src_component
    full[:, 7] = msg_id & 0xFF
    full[:, 8] = (msg_id >> 8) & 0xFF
    full[:, 9] = msg_id >> 16
    full[:, 10 : 10 + width] = body
    end = (10 + length).astype(np.int64)
    rows = np.arange(m, dtype=np.int64)
    crc = mb.crc_rows(full, rows, end, np.full(m, int(cls.crc_extra), dtype=np.int64))
    full[rows, end] = crc & 0xFF  # over the trimmed zeros
    full[rows, end + 1] = crc >> 8
    return full, end + 2


def frame_many(
    cls: Any, records: np.ndarray, seq: np.ndarray, src_system: int, src_component: int
) -> list[bytes]:
    """The frames of :func:`frame_array` as one ``bytes`` each."""
    if len(records) == 0:
        return []
    full, n = frame_array(cls, records, seq, src_system, src_component)
    return [full[k, :ln].tobytes() for k, ln in enumerate(n.tolist())]


def packet_header(pkt: bytes | bytearray) -> tuple[int, int, int, int, bool]:
    """(sysid, compid, msgid, seq, signed) read from a raw v1/v2 packet's header."""
    if pkt[0] == _MAGIC_V2:
        return (
            pkt[5],
            pkt[6],
            pkt[7] | (pkt[8] << 8) | (pkt[9] << 16),
            pkt[4],
            bool(pkt[2] & _SIGNED),
        )
    return pkt[3], pkt[4], pkt[5], pkt[2], False


@dataclass
class LinkCounters:
    """Receive-side counters of one network (for the report)."""

    packets: int = 0
    """Frames read (authenticated or not)."""
    authenticated: int = 0
    """Frames that passed :meth:`Network.authenticate`."""
    decoded: int = 0
    bad_crc: int = 0
    """Frames rejected for their CRC, length or an unknown message id."""
    foreign: dict[int, int] = field(default_factory=dict)
    """sysid -> authenticated packets from an address other than the sysid's pinned one."""
    address_moves: dict[int, int] = field(default_factory=dict)
    """sysid -> times its pinned address moved."""
    link_failures: int = 0
    """TCP connections that closed or failed."""
    truncated: int = 0
    """UDP datagrams longer than a receive row (:data:`showctl.link.batch.ROW_BYTES`): what was
    read of them is taken the per-packet way (their last frame fails its CRC)."""
    bad_signature: dict[int, int] = field(default_factory=dict)
    """sysid -> packets rejected for a missing or wrong signature."""
    unsigned_while_signing: dict[int, int] = field(default_factory=dict)
    signed_without_key: dict[int, int] = field(default_factory=dict)
    """sysid -> signed packets received while we have no key (the vehicle wants signing)."""
    sent: int = 0


class _Endpoint:
    """One socket (a UDP port we listen on, or a TCP connection, re-made when it closes)."""

    def __init__(self, spec: EndpointSpec, network: Network) -> None:
        self.spec = spec
        self.network = network
        self.index = len(network.endpoints)
        """Position in its network's ``endpoints``."""
        self.buf = bytearray()  # TCP stream reassembly
        self.sock: socket.socket | None = self._open()
        self.up = True
        """False while a TCP connection is closed (packets to it are dropped)."""
        self.connecting = False
        """A non-blocking reconnect is in progress (``sock`` waits to be writable)."""
        self.retry_at_s = math.inf
        self.backoff_s = RECONNECT_FIRST_S
        self.closed_reason = ""

    def __str__(self) -> str:
        return f"{self.spec.host}:{self.spec.port}"

    def _open(self) -> socket.socket:
        s = self.spec
        if s.kind == "udp":
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _RCVBUF)
                sock.bind((s.host, s.port))
            except OSError as exc:
                sock.close()
                raise LinkError(f"cannot listen on UDP {s.host}:{s.port}: {exc.strerror}") from None
            sock.setblocking(False)
            return sock
        deadline = time.monotonic() + self.network.connect_timeout_s
        last: OSError | None = None
        while True:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.settimeout(1.0)
            try:
                sock.connect((s.host, s.port))
            except OSError as exc:
                sock.close()
                last = exc
                if time.monotonic() > deadline:
                    break
                time.sleep(0.2)
                continue
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setblocking(False)
            return sock
        why = last.strerror if last is not None and last.strerror else str(last)
        raise LinkError(
            f"cannot connect to TCP {s.host}:{s.port}: {why} (is the autopilot/SITL running?)"
        )

    def read(self, limit: int = 4096) -> list[tuple[bytearray, Any]]:
        """Whole packets available now (non-blocking), with their source addresses.

        A TCP connection that closes or fails is marked down (see :meth:`fail`), never raised.
        """
        out: list[tuple[bytearray, Any]] = []
        sock = self.sock
        if sock is None or not self.up:
            return out
        if self.spec.kind == "udp":
            for _ in range(limit):
                try:
                    data, addr = sock.recvfrom(65535)
                except BlockingIOError:
                    break
                except ConnectionRefusedError:  # ICMP from an earlier send; harmless on UDP
                    continue
                except OSError:
                    break
                n = len(data)
                if n > 2 and data[0] == _MAGIC_V2 and n == 12 + data[1] + (
                    _SIG_LEN if data[2] & _SIGNED else 0
                ):  # one whole MAVLink 2 frame per datagram, as autopilots send
                    out.append((bytearray(data), addr))
                    continue
                pkts, _ = split_packets(bytearray(data))
                out.extend((p, addr) for p in pkts)
            return out
        for _ in range(64):
            try:
                data = sock.recv(1 << 16)
            except BlockingIOError:
                break
            except OSError as exc:
                self.fail(exc.strerror or str(exc))
                break
            if not data:
                self.fail("connection closed")
                break
            self.buf.extend(data)
        pkts, used = split_packets(self.buf)
        if used:
            del self.buf[:used]
        return [(p, None) for p in pkts]

    def fail(self, reason: str) -> None:
        """Mark a TCP connection down and schedule its reconnection (idempotent)."""
        if not self.up and not self.connecting:
            return
        self.network._endpoint_down(self, reason)
        self.up = False
        self.connecting = False
        self.closed_reason = reason
        self._drop_socket()
        self.buf.clear()
        self.retry_at_s = time.monotonic() + self.backoff_s

    def _drop_socket(self) -> None:
        if self.sock is not None:
            self.network._unregister(self)
            try:
                self.sock.close()
            except OSError:
                pass
            self.sock = None

    def try_reconnect(self, now_s: float) -> None:
        """Start a non-blocking reconnect when its backoff is over (TCP, down only)."""
        if self.up or self.connecting or now_s < self.retry_at_s:
            return
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setblocking(False)
        err = sock.connect_ex((self.spec.host, self.spec.port))
        if err not in (0, errno.EINPROGRESS, errno.EWOULDBLOCK):
            sock.close()
            self._backoff(now_s)
            return
        self.sock = sock
        self.connecting = True
        self.network._register(self, selectors.EVENT_WRITE)

    def finish_connect(self, now_s: float) -> None:
        """The reconnecting socket became writable: connected, or back off again."""
        sock = self.sock
        if sock is None or not self.connecting:
            return
        err = sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
        self.network._unregister(self)
        if err != 0:
            try:
                sock.close()
            except OSError:
                pass
            self.sock = None
            self.connecting = False
            self._backoff(now_s)
            return
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.connecting = False
        self.up = True
        self.backoff_s = RECONNECT_FIRST_S
        self.network._register(self, selectors.EVENT_READ)
        self.network._endpoint_up(self)

    def _backoff(self, now_s: float) -> None:
        self.backoff_s = min(2.0 * self.backoff_s, RECONNECT_MAX_S)
        self.retry_at_s = now_s + self.backoff_s

    def send(self, data: bytes, addr: Any) -> None:
        """Send a packet to ``addr`` (UDP) or down the connection (TCP); drops on a full buffer
        or a closed connection (never raises)."""
        sock = self.sock
        if sock is None or not self.up:
            return
        try:
            if self.spec.kind == "udp":
                if addr is not None:
                    sock.sendto(data, addr)
            else:
                sock.send(data)
        except BlockingIOError:
            pass  # the kernel buffer is full: this setpoint is lost, the next one follows
        except OSError as exc:
            if self.spec.kind == "tcp":
                self.fail(exc.strerror or str(exc))

    def close(self) -> None:
        self.up = False
        self.connecting = False
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
            self.sock = None


def _address(ep: _Endpoint, addr: Any) -> str:
    """A route in words: ``udp 127.0.0.1:14540 from 127.0.0.1:40001`` or ``tcp 127.0.0.1:5760``."""
    if addr is None:
        return f"{ep.spec.kind} {ep}"
    return f"{ep.spec.kind} {ep} from {addr[0]}:{addr[1]}"


@dataclass
class RxBatch:
    """Authenticated, routed MAVLink 2 frames of one network, one per row of ``data``, in the
    order read (the vector path's hand-over to :attr:`Network.batch_handler`).

    Attributes
    ----------
    net
        The network.
    data
        The receive buffer: frame ``j`` is ``data[rows[j], :12 + payload_len[j]]`` (+ 13 when
        signed); bytes after it are not the frame's.
    rows, sysid, compid, msgid, seq, signed, payload_len
        ``(M,)`` per frame.
    """

    net: Network
    data: np.ndarray
    rows: np.ndarray
    sysid: np.ndarray
    compid: np.ndarray
    msgid: np.ndarray
    seq: np.ndarray
    signed: np.ndarray
    payload_len: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)

    def packet(self, j: int) -> bytearray:
        """Frame ``j``'s bytes."""
        n = 12 + int(self.payload_len[j]) + (_SIG_LEN if self.signed[j] else 0)
        return bytearray(self.data[int(self.rows[j]), :n].tobytes())

    def messages(self, sel: np.ndarray) -> list[Any]:
        """The messages of frames ``sel``, in that order: those of :func:`record_types` as
        named tuples from their zero-padded payloads (fields as pymavlink's object has them),
        the others through :meth:`Network.decode` (None: undecodable)."""
        kinds = record_types()
        mids = self.msgid[sel].tolist()
        rec = [m in kinds for m in mids]
        out: list[Any] = []
        if any(rec):
            width = _RECORD_WIDTH
            pay = self.payloads(sel, width)
            mv = pay.reshape(-1).data
            self.net.counters.decoded += sum(rec)
        for j, (mid, r) in enumerate(zip(mids, rec, strict=True)):
            if r:
                unpacker, nt = kinds[mid]
                out.append(nt._make(unpacker.unpack_from(mv, j * width)))
            else:
                k = int(sel[j])
                out.append(self.net.decode(self.packet(k), mid, bool(self.signed[k])))
        return out

    def payloads(self, sel: np.ndarray, size: int) -> np.ndarray:
        """``(len(sel), size)`` the payloads of frames ``sel``, zero-padded to ``size`` bytes
        (MAVLink 2 trims trailing zero bytes off a payload)."""
        p: np.ndarray = self.data[self.rows[sel], 10 : 10 + size].copy()
        p[np.arange(size)[None, :] >= self.payload_len[sel][:, None]] = 0
        return p


class Network:
    """One MAVLink system-id space over one or more endpoints.

    Parameters
    ----------
    index
        Network number (shown in messages, part of each vehicle's key).
    specs
        Endpoints to open.
    signing_key
        32-byte MAVLink 2 signing key, or None. With a key, outgoing packets are signed and
        incoming ones must carry a valid signature (unsigned or wrongly signed packets are dropped
        and counted per sysid, so fly can name the vehicle and the reason).
    tlog_path
        Where to write this network's ``.tlog`` (None: no log).
    decode_ids
        Message ids to decode; others are only authenticated, counted and logged (PX4 sends ~37
        types).

    Callbacks (set by the owner; all optional): ``on_address_moved(sysid, old, new)`` (words),
    ``on_link_closed(endpoint, reason)``, ``on_link_reopened(endpoint)``.
    """

    def __init__(
        self,
        index: int,
        specs: Iterable[EndpointSpec],
        *,
        signing_key: bytes | None = None,
        tlog_path: str | Path | None = None,
        decode_ids: set[int] | None = None,
        connect_timeout_s: float = 5.0,
    ) -> None:
        self.index = index
        self.connect_timeout_s = connect_timeout_s
        self.counters = LinkCounters()
        self.decode_ids = decode_ids
        self.signing_key = signing_key
        self._packer = mav.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.setpoint_dtype = payload_dtype(mav.MAVLink_set_position_target_local_ned_message)
        """Wire layout of SET_POSITION_TARGET_LOCAL_NED (records for :meth:`send_records`)."""
        self.batching = True
        """Decode LOCAL_POSITION_NED with ``struct`` and frame :meth:`send_records` together
        (False: pymavlink's objects for each message, the benchmark's reference path)."""
        self._parser = mav.MAVLink(None)  # decodes frames already authenticated (no key)
        self._verifier = mav.MAVLink(None)  # pymavlink's signature check and replay window
        if signing_key is not None:
            self._packer.signing.secret_key = signing_key
            self._packer.signing.sign_outgoing = True
            self._packer.signing.link_id = index & 0xFF
            self._packer.signing.timestamp = signing_timestamp()
            self._verifier.signing.secret_key = signing_key
            self._verifier.signing.timestamp = signing_timestamp()
        self.tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        self.endpoints: list[_Endpoint] = []
        self.routes: dict[int, tuple[_Endpoint, Any]] = {}
        """sysid -> its pinned (endpoint, address)."""
        self._heard_s = np.full(256, -np.inf)
        """sysid -> when its pinned address last sent an authenticated packet (clock s)."""
        self._route_ep = np.full(256, -1, dtype=np.int64)
        self._route_key = np.full(256, -2, dtype=np.int64)
        """sysid -> its pinned endpoint's index and address key (:func:`batch.addr_key`), the
        vector path's copy of ``routes``."""
        self.vector = os.environ.get("SHOWCTL_LINK_PATH", "vector") != "packet"
        """Read UDP endpoints many datagrams per call and check, route and hand them over as
        arrays (:meth:`receive_many`); send packed frames with one call per endpoint. False: one
        ``recvfrom``/``sendto`` per packet (the previous path, a benchmark baseline; also
        ``SHOWCTL_LINK_PATH=packet`` in the environment)."""
        self.batch_handler: Callable[[RxBatch, float], np.ndarray] | None = None
        """Takes the vector path's authenticated, routed frames as arrays (the fleet); returns
        which it consumed. It consumes all frames of a sysid or none: the rest are handed to
        ``handle`` one by one, in order."""
        self._rx: mb.RecvBuffer | None = None
        self.claims: dict[int, dict[str, float]] = {}
        """sysid -> {address in words: last time} of authenticated HEARTBEATs from addresses
        other than the pinned one (discovery refuses a sysid heard from two live addresses)."""
        self.on_address_moved: Callable[[int, str, str], None] | None = None
        self.on_link_closed: Callable[[str, str], None] | None = None
        self.on_link_reopened: Callable[[str], None] | None = None
        self._sel: selectors.BaseSelector | None = None
        try:
            for s in specs:
                self.endpoints.append(_Endpoint(s, self))
        except LinkError:
            self.close()
            raise

    def __repr__(self) -> str:
        return f"Network({self.index}, {[str(e.spec) for e in self.endpoints]})"

    def describe(self) -> str:
        """Short human description, e.g. ``udp:0.0.0.0:14540..14549``."""
        if not self.endpoints:
            return "(no endpoints)"
        first, last = self.endpoints[0].spec, self.endpoints[-1].spec
        if len(self.endpoints) == 1:
            return str(first)
        return f"{first}..{last.port} ({len(self.endpoints)} endpoints)"

    def register(self, sel: selectors.BaseSelector) -> None:
        """Register every endpoint's socket with ``sel`` (data: (network, endpoint))."""
        self._sel = sel
        for ep in self.endpoints:
            if ep.sock is not None:
                sel.register(ep.sock, selectors.EVENT_READ, (self, ep))

    def _register(self, ep: _Endpoint, events: int) -> None:
        if self._sel is not None and ep.sock is not None:
            self._sel.register(ep.sock, events, (self, ep))

    def _unregister(self, ep: _Endpoint) -> None:
        if self._sel is not None and ep.sock is not None:
            with contextlib.suppress(KeyError, ValueError, OSError):
                self._sel.unregister(ep.sock)

    def _endpoint_down(self, ep: _Endpoint, reason: str) -> None:
        if ep.up:
            self.counters.link_failures += 1
            if self.on_link_closed is not None:
                self.on_link_closed(f"{ep.spec.kind} {ep}", reason)

    def _endpoint_up(self, ep: _Endpoint) -> None:
        if self.on_link_reopened is not None:
            self.on_link_reopened(f"{ep.spec.kind} {ep}")

    def maintain(self, now_s: float) -> None:
        """Reconnect closed TCP endpoints whose backoff is over (non-blocking); flush the tlog."""
        for ep in self.endpoints:
            if not ep.up:
                ep.try_reconnect(time.monotonic())
        if self.tlog is not None and time.monotonic() - self.tlog._flushed_s >= TLOG_FLUSH_S:
            self.tlog.flush()

    def endpoint_up(self, sysid: int) -> bool:
        """Whether the pinned endpoint of ``sysid`` is connected (UDP: always)."""
        route = self.routes.get(sysid)
        return route is not None and route[0].up

    def authenticate(self, pkt: bytearray) -> str | None:
        """Why ``pkt`` is rejected (``crc``: length, CRC or an unknown message; ``unsigned``:
        no signature while we have a key; ``signature``: wrong signature or replayed
        timestamp), or None when it passes. Without a key a signed frame passes on its CRC."""
        n = len(pkt)
        if pkt[0] == _MAGIC_V2:
            if n < 12:
                return "crc"
            signed = bool(pkt[2] & _SIGNED)
            body_end = n - (_SIG_LEN if signed else 0)
            msgid = pkt[7] | (pkt[8] << 8) | (pkt[9] << 16)
            if body_end - 12 != pkt[1]:
                return "crc"
        else:
            if n < 8:
                return "crc"
            signed = False
            body_end = n
            msgid = pkt[5]
            if body_end - 8 != pkt[1]:
                return "crc"
        extra = _CRC_EXTRA.get(msgid)
        if extra is None:
            return "crc"
        if _mcrf4xx is not None:
            crc = _mcrf4xx(extra, _mcrf4xx(memoryview(pkt)[1 : body_end - 2], 0xFFFF))
        else:  # pragma: no cover - without fastcrc
            acc = x25crc(pkt[1 : body_end - 2])
            acc.accumulate(extra)
            crc = acc.crc
        if crc != (pkt[body_end - 2] | (pkt[body_end - 1] << 8)):
            return "crc"
        key = self.signing_key
        if key is None:
            return None
        if not signed:
            return "unsigned"
        # the signature first: pymavlink's check stores the stream's timestamp before comparing
        if hashlib.sha256(key + bytes(pkt[:-6])).digest()[:6] != bytes(pkt[-6:]):
            return "signature"
        if not self._verifier.check_signature(pkt, pkt[5], pkt[6]):
            return "signature"  # replayed or too old (pymavlink's replay window)
        return None

    @property
    def route_heard_s(self) -> dict[int, float]:
        """sysid -> when its pinned address last sent an authenticated packet (clock s)."""
        heard = np.flatnonzero(np.isfinite(self._heard_s))
        return {int(s): float(self._heard_s[s]) for s in heard}

    def _pin(self, sysid: int, ep: _Endpoint, addr: Any) -> None:
        self.routes[sysid] = (ep, addr)
        self._route_ep[sysid] = ep.index
        self._route_key[sysid] = mb.addr_key(addr) if ep.spec.kind == "udp" else -1

    def receive(
        self, ep: _Endpoint, handle: Callable[[int, Any, bytearray], None], now_s: float
    ) -> None:
        """Read ``ep`` dry and call ``handle(sysid, message_or_None, raw)`` for each packet that
        is authenticated and comes from its sysid's pinned address (see the module docstring).

        ``message`` is None for packets not in ``decode_ids``.
        """
        wall = time.time()
        for pkt, addr in ep.read():
            self._receive_packet(ep, pkt, addr, handle, now_s, wall)

    def _receive_packet(
        self, ep: _Endpoint, pkt: bytearray, addr: Any,
        handle: Callable[[int, Any, bytearray], None], now_s: float, wall: float,
    ) -> None:  # fmt: skip
        """One packet the per-packet way: count, log, authenticate, route, decode, hand over."""
        c = self.counters
        c.packets += 1
        if self.tlog is not None:
            self.tlog.write(pkt, wall)
        why = self.authenticate(pkt)
        sysid, _compid, msgid, _seq, signed = packet_header(pkt)
        if why is not None:
            if why == "crc":
                c.bad_crc += 1
            else:
                d = c.unsigned_while_signing if why == "unsigned" else c.bad_signature
                d[sysid] = d.get(sysid, 0) + 1
            return
        c.authenticated += 1
        if sysid == 0 or sysid == GCS_SYSID:
            return
        if not self._route(ep, addr, sysid, msgid, now_s):
            return
        if self.signing_key is None and signed:
            c.signed_without_key[sysid] = c.signed_without_key.get(sysid, 0) + 1
        self._deliver(pkt, sysid, msgid, signed, handle)

    def _route(self, ep: _Endpoint, addr: Any, sysid: int, msgid: int, now_s: float) -> bool:
        """Whether an authenticated packet of ``sysid`` from ``(ep, addr)`` is taken: pins an
        unknown sysid by its HEARTBEAT, moves a route (see the module docstring), counts the
        rest as foreign; a taken packet marks the route heard at ``now_s``."""
        c = self.counters
        route = self.routes.get(sysid)
        if route is None:
            if msgid != mav.MAVLINK_MSG_ID_HEARTBEAT:  # a system is pinned by its HEARTBEAT
                c.foreign[sysid] = c.foreign.get(sysid, 0) + 1
                return False
            self._pin(sysid, ep, addr)
        elif route[0] is not ep or route[1] != addr:
            if msgid == mav.MAVLINK_MSG_ID_HEARTBEAT:
                self.claims.setdefault(sysid, {})[_address(ep, addr)] = now_s
            silent = now_s - self._heard_s[sysid] >= MOVE_AFTER_SILENT_S
            unsigned_ok = msgid == mav.MAVLINK_MSG_ID_HEARTBEAT and (silent or not route[0].up)
            if not (self.signing_key is not None or unsigned_ok):
                c.foreign[sysid] = c.foreign.get(sysid, 0) + 1
                return False
            old = _address(*route)
            self._pin(sysid, ep, addr)
            c.address_moves[sysid] = c.address_moves.get(sysid, 0) + 1
            if self.on_address_moved is not None:
                self.on_address_moved(sysid, old, _address(ep, addr))
        self._heard_s[sysid] = now_s
        return True

    def decode(self, pkt: bytearray, msgid: int, signed: bool) -> Any:
        """The message of an authenticated v1/v2 frame (None: undecodable, counted as bad).

        With :attr:`batching`, LOCAL_POSITION_NED is a :class:`LocalPositionNed` and the
        telemetry of :data:`_STRUCT_DECODE` a :class:`StructMessage`; the rest (and everything
        without batching) pymavlink's objects."""
        c = self.counters
        if pkt[0] == _MAGIC_V2 and self.batching:
            if msgid == _LPN_ID:  # the loop's stream: a named tuple of the payload
                end = len(pkt) - (_SIG_LEN if signed else 0) - 2
                payload = bytes(pkt[10:end])
                if len(payload) < _LPN.size:
                    payload += _LPN_PAD[len(payload) :]
                c.decoded += 1
                return LocalPositionNed._make(_LPN.unpack(payload))
            dec = _STRUCT_DECODE.get(msgid)
            if dec is not None:
                unpacker, names, mtype = dec
                end = len(pkt) - (_SIG_LEN if signed else 0) - 2
                payload = bytes(pkt[10:end])
                if len(payload) < unpacker.size:
                    payload += bytes(unpacker.size - len(payload))
                c.decoded += 1
                return StructMessage(mtype, dict(zip(names, unpacker.unpack(payload), strict=True)))
        try:
            msg = self._parser.decode(pkt)
        except mav.MAVError:
            c.bad_crc += 1  # authenticated but undecodable (cannot happen for a good CRC)
            return None
        c.decoded += 1
        return msg

    def _deliver(
        self, pkt: bytearray, sysid: int, msgid: int, signed: bool,
        handle: Callable[[int, Any, bytearray], None],
    ) -> None:  # fmt: skip
        if self.decode_ids is not None and msgid not in self.decode_ids:
            handle(sysid, None, pkt)
            return
        msg = self.decode(pkt, msgid, signed)
        if msg is not None:
            handle(sysid, msg, pkt)

    # --- the vector path ----------------------------------------------------------------------
    def receive_many(
        self, eps: Sequence[_Endpoint], handle: Callable[[int, Any, bytearray], None],
        now_s: float,
    ) -> int:  # fmt: skip
        """Read the readable endpoints ``eps`` of this network dry; what :meth:`receive` does
        for each, with the UDP ones read many datagrams per call and checked as arrays (see
        :class:`RxBatch`). Returns the number of frames read.

        The vector path runs for unsigned networks with :attr:`vector` and :attr:`batching`;
        signing, TCP and datagrams that are not one whole MAVLink 2 frame take the per-packet
        path, in order. Up to four buffers of 1024 datagrams are read per call (the rest waits for
        the next poll, so a backlog cannot hold a tick up for long)."""
        before = self.counters.packets
        fast = self.vector and self.batching and self.signing_key is None
        udp = []
        for ep in eps:
            if fast and ep.spec.kind == "udp" and ep.sock is not None and ep.up:
                udp.append(ep)
            else:
                self.receive(ep, handle, now_s)
        if not udp:
            return self.counters.packets - before
        if self._rx is None:
            self._rx = mb.RecvBuffer(1024)
        rx = self._rx
        ep_of = np.zeros(rx.rows, dtype=np.int64)
        pending = udp
        for _ in range(4):
            n = 0
            more: list[_Endpoint] = []  # endpoints that may hold more than this buffer took
            for i, ep in enumerate(pending):
                if n >= rx.rows:
                    more.extend(pending[i:])
                    break
                if ep.sock is None:
                    continue
                got = rx.fill(ep.sock, n)
                ep_of[n : n + got] = ep.index
                n += got
                if n >= rx.rows:
                    more.append(ep)
            if n == 0:
                break
            self._rows(rx, n, ep_of, handle, now_s)
            if not more:
                break
            pending = more
        return self.counters.packets - before

    def _rows(
        self, rx: mb.RecvBuffer, n: int, ep_of: np.ndarray,
        handle: Callable[[int, Any, bytearray], None], now_s: float,
    ) -> None:  # fmt: skip
        """Rows ``0..n`` of ``rx``: runs of single MAVLink 2 frames as arrays, any other datagram
        split and taken packet by packet, in the order read."""
        data = rx.data
        length = rx.length[:n]
        head = data[:n, :3]
        signed = (head[:, 2] & _SIGNED) != 0
        single = (
            (length >= 12) & (head[:, 0] == _MAGIC_V2) & ~rx.truncated[:n]
            & (length == 12 + head[:, 1].astype(np.int64) + np.where(signed, _SIG_LEN, 0))
        )  # fmt: skip
        wall = time.time()
        odd = np.flatnonzero(~single)
        if len(odd) > 8:  # many odd datagrams (a flood of garbage?): all the per-packet way
            for k in range(n):
                self._odd_row(rx, k, ep_of, handle, now_s, wall)
            return
        start = 0
        for k in [*odd.tolist(), n]:
            if k > start:
                self._frames(rx, np.arange(start, k), ep_of, handle, now_s, wall)
            if k < n:
                self._odd_row(rx, k, ep_of, handle, now_s, wall)
            start = k + 1

    def _odd_row(
        self, rx: mb.RecvBuffer, k: int, ep_of: np.ndarray,
        handle: Callable[[int, Any, bytearray], None], now_s: float, wall: float,
    ) -> None:  # fmt: skip
        ep = self.endpoints[int(ep_of[k])]
        addr = mb.key_addr(int(rx.addr_key[k]))
        if rx.truncated[k]:
            self.counters.truncated += 1
        pkts, _ = split_packets(rx.row_bytes(k))
        for pkt in pkts:
            self._receive_packet(ep, pkt, addr, handle, now_s, wall)

    def _frames(
        self, rx: mb.RecvBuffer, rows: np.ndarray, ep_of: np.ndarray,
        handle: Callable[[int, Any, bytearray], None], now_s: float, wall: float,
    ) -> None:  # fmt: skip
        """Rows that each hold one whole unsigned-network MAVLink 2 frame: what
        :meth:`_receive_packet` does, as arrays."""
        c = self.counters
        data = rx.data
        m = len(rows)
        c.packets += m
        length = rx.length[rows]
        if self.tlog is not None:
            for k, ln in zip(rows.tolist(), length.tolist(), strict=True):
                self.tlog.write(data[k, :ln].tobytes(), wall)
        hdr = data[rows, :10].astype(np.int64)
        signed = (hdr[:, 2] & _SIGNED) != 0
        msgid = hdr[:, 7] | (hdr[:, 8] << 8) | (hdr[:, 9] << 16)
        extra = mb.CRC_EXTRA[np.minimum(msgid, 0xFFFF)].astype(np.int64)
        extra[msgid > 0xFFFF] = -1
        end = length - 2 - np.where(signed, _SIG_LEN, 0)
        known = extra >= 0
        kr = np.flatnonzero(known)
        crc = mb.crc_rows(data, rows[kr], end[kr], extra[kr])
        rk = rows[kr]
        ek = end[kr]
        wire = data[rk, ek].astype(np.uint16) | (data[rk, ek + 1].astype(np.uint16) << 8)
        good = kr[crc == wire]
        c.bad_crc += m - len(good)
        c.authenticated += len(good)
        sysid = hdr[good, 5]
        keep = (sysid != 0) & (sysid != GCS_SYSID)
        good, sysid = good[keep], sysid[keep]
        if len(good) == 0:
            return
        r = rows[good]
        pinned = (self._route_ep[sysid] == ep_of[r]) & (self._route_key[sysid] == rx.addr_key[r])
        if not pinned.all():
            slow = np.isin(sysid, np.unique(sysid[~pinned]))
        else:
            slow = np.zeros(len(good), dtype=bool)
        fg = good[~slow]
        if len(fg):
            fs = sysid[~slow]
            self._heard_s[fs] = now_s
            sg = signed[fg]
            if sg.any():
                for s in fs[sg].tolist():
                    c.signed_without_key[s] = c.signed_without_key.get(s, 0) + 1
            b = RxBatch(self, data, rows[fg], fs, hdr[fg, 6], msgid[fg], hdr[fg, 4], sg,
                        hdr[fg, 1])  # fmt: skip
            taken = (
                self.batch_handler(b, now_s) if self.batch_handler is not None
                else np.zeros(len(fg), dtype=bool)
            )  # fmt: skip
            for j in np.flatnonzero(~taken).tolist():
                k = int(b.rows[j])
                self._deliver(rx.row_bytes(k), int(b.sysid[j]), int(b.msgid[j]), bool(b.signed[j]),
                              handle)  # fmt: skip
        for j in np.flatnonzero(slow).tolist():
            g = int(good[j])
            k = int(rows[g])
            sid, mid, sgn = int(sysid[j]), int(msgid[g]), bool(signed[g])
            ep = self.endpoints[int(ep_of[k])]
            if not self._route(ep, mb.key_addr(int(rx.addr_key[k])), sid, mid, now_s):
                continue
            if sgn:
                c.signed_without_key[sid] = c.signed_without_key.get(sid, 0) + 1
            self._deliver(rx.row_bytes(k), sid, mid, sgn, handle)

    def address_of(self, sysid: int) -> str | None:
        """The pinned address of ``sysid`` in words, or None."""
        route = self.routes.get(sysid)
        return None if route is None else _address(*route)

    def send(self, sysid: int, msg: Any) -> bool:
        """Pack and send ``msg`` to vehicle ``sysid``; False if its address is not known yet."""
        route = self.routes.get(sysid)
        if route is None:
            return False
        data = msg.pack(self._packer)
        self._packer.seq = (self._packer.seq + 1) & 0xFF
        route[0].send(data, route[1])
        self.counters.sent += 1
        if self.tlog is not None:
            self.tlog.write(data)
        return True

    def send_records(self, sysids: Sequence[int], cls: Any, records: np.ndarray) -> int:
        """Send one message of type ``cls`` to each of ``sysids``: ``records`` their payloads
        (``(M,)`` of :func:`payload_dtype`, wire order), framed together with consecutive
        sequence numbers (the bytes pymavlink packs; signed links pack each through pymavlink).
        Vehicles whose address is not known yet are skipped; returns how many were sent."""
        packer = self._packer
        routes = [self.routes.get(int(s)) for s in sysids]
        keep = [k for k, r in enumerate(routes) if r is not None]
        if not keep:
            return 0
        if len(keep) < len(routes):
            records = records[keep]
        if packer.signing.sign_outgoing or not self.batching:
            names = cls.ordered_fieldnames
            frames = []
            for rec in records.tolist():
                frames.append(bytes(cls(**dict(zip(names, rec, strict=True))).pack(packer)))
                packer.seq = (packer.seq + 1) & 0xFF
        else:
            seq = (packer.seq + np.arange(len(keep))) & 0xFF
            full, lengths = frame_array(cls, records, seq, packer.srcSystem, packer.srcComponent)
            packer.seq = (packer.seq + len(keep)) & 0xFF
            if self.vector:
                self._send_array(full, lengths, [routes[k] for k in keep])  # type: ignore[misc]
                return len(keep)
            frames = [full[k, :ln].tobytes() for k, ln in enumerate(lengths.tolist())]
        tlog = self.tlog
        for k, data in zip(keep, frames, strict=True):
            ep, addr = routes[k]  # type: ignore[misc]  # kept: not None
            ep.send(data, addr)
            if tlog is not None:
                tlog.write(data)
        self.counters.sent += len(frames)
        return len(frames)

    def _send_array(
        self, full: np.ndarray, lengths: np.ndarray, routes: list[tuple[_Endpoint, Any]]
    ) -> None:
        """Frames ``full[k, :lengths[k]]`` to ``routes[k]``: one ``sendmmsg`` per UDP endpoint
        (:func:`showctl.link.batch.send_many`), TCP frames one by one."""
        tlog = self.tlog
        if tlog is not None:
            for k, ln in enumerate(lengths.tolist()):
                tlog.write(full[k, :ln].tobytes())
        self.counters.sent += len(routes)
        by_ep: dict[int, list[int]] = {}
        for k, (ep, _addr) in enumerate(routes):
            by_ep.setdefault(id(ep), []).append(k)
        stride = full.shape[1]
        blob = np.ascontiguousarray(full).reshape(-1)
        for ks in by_ep.values():
            ep = routes[ks[0]][0]
            if ep.spec.kind != "udp" or len(ks) == 1:
                for k in ks:
                    ep.send(full[k, : int(lengths[k])].tobytes(), routes[k][1])
                continue
            if ep.sock is None or not ep.up:
                continue
            idx = np.asarray(ks, dtype=np.int64)
            addrs = [routes[k][1] for k in ks]
            one = addrs[0]
            mb.send_many(ep.sock, blob, idx * stride, lengths[idx],
                         one if all(a == one for a in addrs) else addrs)  # fmt: skip

    def flush(self) -> None:
        """Flush the tlog to the OS (on a signal, before anything else)."""
        if self.tlog is not None:
            self.tlog.flush()

    def close(self) -> None:
        """Close sockets and the tlog (idempotent)."""
        for ep in self.endpoints:
            self._unregister(ep)
            ep.close()
        self.endpoints = []
        if self.tlog is not None:
            self.tlog.close()
