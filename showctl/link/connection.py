"""MAVLink transports: UDP listen ports, UDP shared networks, TCP clients; signing; .tlog files.

The only module of showctl that opens sockets. A :class:`Network` is one MAVLink system-id space
(sysids 1..250): one or more endpoints (UDP sockets we listen on, or TCP connections we make), one
outgoing packer (sequence numbers, MAVLink 2 signing) and one ``.tlog``. Vehicles are told apart by
the sysid in each packet's header; a reply goes back to the address (UDP) or connection (TCP) the
vehicle was last heard on.

Specs (the ``--udp`` / ``--tcp`` options of ``showctl fly``)
-----------------------------------------------------------
* ``14540-14549``: UDP ports listened on at every interface, one vehicle per port, PX4-SITL style
  (instance i sends to 14540 + i). ``127.0.0.1:14540-14549`` listens on loopback only.
* ``HOST:PORT``: one UDP port (at HOST) shared by many vehicles, told apart by sysid.
* ``--tcp HOST:PORT[,HOST:PORT...]``: TCP connections to ArduPilot SITL (5760 + 10 i).

Each ``--udp`` spec is a network; all ``--tcp`` endpoints together form one network.
"""

from __future__ import annotations

import errno
import selectors
import socket
import struct
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.errors import LinkError, UsageError
from showctl.link.messages import GCS_COMPID, GCS_SYSID

_MAGIC_V1 = 0xFE
_MAGIC_V2 = 0xFD
_SIGNED = mav.MAVLINK_IFLAG_SIGNED
_RCVBUF = 4 * 1024 * 1024
_TLOG_HEADER = struct.Struct(">Q")
_SIGNING_EPOCH_S = 1420070400  # 2015-01-01T00:00:00Z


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

    def write(self, packet: bytes | bytearray, t_s: float | None = None) -> None:
        """Append one raw packet stamped ``t_s`` (wall clock, s; now if None)."""
        if self._f is None:
            return
        t_us = int((time.time() if t_s is None else t_s) * 1e6)
        self._f.write(_TLOG_HEADER.pack(t_us))
        self._f.write(packet)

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
    decoded: int = 0
    bad_crc: int = 0
    bad_signature: dict[int, int] = field(default_factory=dict)
    """sysid -> packets rejected for a missing or wrong signature."""
    unsigned_while_signing: dict[int, int] = field(default_factory=dict)
    signed_without_key: dict[int, int] = field(default_factory=dict)
    """sysid -> signed packets received while we have no key (the vehicle wants signing)."""
    sent: int = 0


class _Endpoint:
    """One socket (a UDP port we listen on, or a TCP connection)."""

    def __init__(self, spec: EndpointSpec, network: Network) -> None:
        self.spec = spec
        self.network = network
        self.buf = bytearray()  # TCP stream reassembly
        self.sock = self._open()
        self.peer: Any = None  # last UDP source address (one-vehicle ports)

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
        """Whole packets available now (non-blocking), with their source addresses."""
        out: list[tuple[bytearray, Any]] = []
        if self.spec.kind == "udp":
            for _ in range(limit):
                try:
                    data, addr = self.sock.recvfrom(65535)
                except BlockingIOError:
                    break
                except ConnectionRefusedError:  # ICMP from an earlier send; harmless on UDP
                    continue
                pkts, _ = split_packets(bytearray(data))
                out.extend((p, addr) for p in pkts)
            return out
        for _ in range(64):
            try:
                data = self.sock.recv(1 << 16)
            except BlockingIOError:
                break
            except OSError as exc:
                raise LinkError(f"TCP {self.spec.host}:{self.spec.port}: {exc.strerror}") from None
            if not data:
                raise LinkError(f"TCP {self.spec.host}:{self.spec.port}: connection closed")
            self.buf.extend(data)
        pkts, used = split_packets(self.buf)
        if used:
            del self.buf[:used]
        return [(p, None) for p in pkts]

    def send(self, data: bytes, addr: Any) -> None:
        """Send a packet to ``addr`` (UDP) or down the connection (TCP); drops on a full buffer."""
        try:
            if self.spec.kind == "udp":
                if addr is not None:
                    self.sock.sendto(data, addr)
            else:
                self.sock.send(data)
        except BlockingIOError:
            pass  # the kernel buffer is full: this setpoint is lost, the next one follows
        except OSError as exc:
            if exc.errno in (errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH):
                return
            raise LinkError(f"{self.spec}: send failed: {exc.strerror}") from None

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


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
        Message ids to decode; others are only counted and logged (PX4 sends ~37 types).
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
        self._parser = mav.MAVLink(None)
        if signing_key is not None:
            self._packer.signing.secret_key = signing_key
            self._packer.signing.sign_outgoing = True
            self._packer.signing.link_id = index & 0xFF
            self._packer.signing.timestamp = signing_timestamp()
            self._parser.signing.secret_key = signing_key
            self._parser.signing.timestamp = signing_timestamp()
            self._parser.signing.allow_unsigned_callback = None
        self.tlog = TlogWriter(tlog_path) if tlog_path is not None else None
        self.endpoints: list[_Endpoint] = []
        self.routes: dict[int, tuple[_Endpoint, Any]] = {}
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
        for ep in self.endpoints:
            sel.register(ep.sock, selectors.EVENT_READ, (self, ep))

    def receive(
        self, ep: _Endpoint, handle: Callable[[int, Any, bytearray], None], now_s: float
    ) -> None:
        """Read ``ep`` dry and call ``handle(sysid, message_or_None, raw)`` for each packet.

        ``message`` is None for packets not in ``decode_ids`` and for rejected ones.
        """
        c = self.counters
        tlog = self.tlog
        wall = time.time()
        for pkt, addr in ep.read():
            c.packets += 1
            if tlog is not None:
                tlog.write(pkt, wall)
            sysid, _compid, msgid, _seq, signed = packet_header(pkt)
            if sysid == 0 or sysid == GCS_SYSID:
                continue
            route = self.routes.get(sysid)
            if route is None or route[0] is not ep or route[1] != addr:
                if self.signing_key is None or signed:
                    self.routes[sysid] = (ep, addr)
            if self.signing_key is None and signed:
                c.signed_without_key[sysid] = c.signed_without_key.get(sysid, 0) + 1
            if self.decode_ids is not None and msgid not in self.decode_ids:
                handle(sysid, None, pkt)
                continue
            try:
                msg = self._parser.decode(pkt)
            except mav.MAVError as exc:
                if "signature" in str(exc):
                    d = c.unsigned_while_signing if not signed else c.bad_signature
                    d[sysid] = d.get(sysid, 0) + 1
                else:
                    c.bad_crc += 1
                handle(sysid, None, pkt)
                continue
            c.decoded += 1
            handle(sysid, msg, pkt)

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

    def close(self) -> None:
        """Close sockets and the tlog (idempotent)."""
        for ep in self.endpoints:
            ep.close()
        self.endpoints = []
        if self.tlog is not None:
            self.tlog.close()
