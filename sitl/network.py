"""Transport: UDP (PX4-SITL style per-vehicle ports or shared show-network ports), TCP servers
(ArduPilot SITL style), MAVLink 2 signing setup and free-port helpers.

Only this module touches sockets. A :class:`Link` is one transport endpoint carrying one or more
vehicles (one vehicle per link with per-vehicle ports or TCP; all vehicles of a network with a
shared port, told apart by ``target_system``).
"""

from __future__ import annotations

import errno
import socket
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import common as mavc

#: messages accepted unsigned on a signed link (as PX4's mavlink signing does)
UNSIGNED_OK = frozenset({mavc.MAVLINK_MSG_ID_HEARTBEAT, mavc.MAVLINK_MSG_ID_RADIO_STATUS})

_TCP_MAX_BUFFER = 4 * 1024 * 1024

READ_BATCH = 1000
"""Datagrams a UDP link reads per loop pass: a burst (a parameter sweep of 1000 vehicles) is
spread over passes, so physics and telemetry are not held up behind it."""


def _port_block_free(host: str, start: int, n: int, kind: int) -> bool:
    socks: list[socket.socket] = []
    try:
        for p in range(start, start + n):
            s = socket.socket(socket.AF_INET, kind)
            socks.append(s)
            if kind == socket.SOCK_STREAM:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, p))
        return True
    except OSError:
        return False
    finally:
        for s in socks:
            s.close()


def _free_ports(n: int, host: str, kind: int, stride: int = 1) -> list[int]:
    import random

    rnd = random.Random()
    span = (n - 1) * stride + 1
    for _ in range(200):
        start = rnd.randrange(20000, 60000 - span)
        ports = [start + k * stride for k in range(n)]
        if all(_port_block_free(host, p, 1, kind) for p in ports):
            return ports
    raise OSError(f"no block of {n} free ports found on {host}")


def free_udp_ports(n: int, host: str = "127.0.0.1") -> list[int]:
    """``n`` consecutive UDP ports that are free on ``host`` right now (racy, as any such helper).

    Parameters
    ----------
    n
        How many consecutive ports.
    host
        Address to test the binding on (loopback by default).
    """
    import random

    rnd = random.Random()
    for _ in range(200):
        start = rnd.randrange(20000, 60000 - n)
        if _port_block_free(host, start, n, socket.SOCK_DGRAM):
            return list(range(start, start + n))
    raise OSError(f"no block of {n} free UDP ports found on {host}")


def free_tcp_ports(n: int, host: str = "127.0.0.1", stride: int = 10) -> list[int]:
    """``n`` free TCP ports ``base + stride * k`` (ArduPilot SITL spacing 10 by default)."""
    return _free_ports(n, host, socket.SOCK_STREAM, stride)


def allow_unsigned(_mav: Any, msg_id: int) -> bool:
    """pymavlink ``allow_unsigned_callback``: HEARTBEAT and RADIO_STATUS pass unsigned."""
    return msg_id in UNSIGNED_OK


def setup_signing(mav: Any, key: bytes | None, link_id: int) -> None:
    """Configure a pymavlink ``MAVLink`` object for MAVLink 2 signing with ``key`` (32 bytes).

    Outgoing frames are signed; incoming unsigned or badly signed frames are rejected except
    HEARTBEAT and RADIO_STATUS.
    """
    if key is None:
        return
    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id & 0xFF
    mav.signing.allow_unsigned_callback = allow_unsigned
    # pymavlink starts its timestamp at 0 and bumps it per message; start from "now" as an
    # autopilot with a clock does (10 us units since 2015-01-01).
    import time

    mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)


class Link:
    """One transport endpoint of the emulator.

    Attributes
    ----------
    vehicles
        Indices of the vehicles this link carries.
    parser
        pymavlink ``MAVLink`` used to parse what arrives (holds the signing state).
    """

    kind = "udp"

    def __init__(self, vehicles: list[int], parser: Any) -> None:
        self.vehicles = vehicles
        self.parser = parser
        self.sock: socket.socket | None = None
        self.bytes_out = 0
        self.bytes_in = 0
        self.send_errors = 0
        #: messages ignored for a missing or bad signature
        self.rejected = 0
        #: sysid -> vehicle index for routing
        self.by_sysid: dict[int, int] = {}

    def fileno_list(self) -> list[socket.socket]:
        """Sockets to watch for reading."""
        return [self.sock] if self.sock is not None else []

    def send(self, buf: bytes) -> None:
        """Send one MAVLink frame (best effort)."""
        raise NotImplementedError

    def on_readable(self, sock: socket.socket) -> list[bytes]:
        """Read what is waiting on ``sock``; returns the datagrams / chunks."""
        raise NotImplementedError

    def flush(self) -> None:
        """Push out buffered bytes (TCP)."""

    def close(self) -> None:
        """Close the sockets."""
        if self.sock is not None:
            self.sock.close()
            self.sock = None


class UdpLink(Link):
    """UDP: bound to an ephemeral loopback port, sends to ``dest`` until a partner talks to it,
    then answers the last sender (PX4 SITL behaviour)."""

    kind = "udp"

    def __init__(self, vehicles: list[int], parser: Any, host: str, dest_port: int) -> None:
        super().__init__(vehicles, parser)
        self.default_dest = (host, dest_port)
        self.dest = self.default_dest
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((host, 0))
        s.setblocking(False)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)  # bursts of 1000 vehicles
        self.sock = s

    def send(self, buf: bytes) -> None:
        if self.sock is None:
            return
        try:
            self.sock.sendto(buf, self.dest)
            self.bytes_out += len(buf)
        except (BlockingIOError, ConnectionRefusedError):
            self.send_errors += 1  # no listener / full buffer: UDP drops, as a radio would
        except OSError as exc:
            if exc.errno not in (errno.ENOBUFS, errno.EAGAIN):
                raise
            self.send_errors += 1

    def on_readable(self, sock: socket.socket) -> list[bytes]:
        out = []
        for _ in range(READ_BATCH):  # the rest waits for the next loop pass (telemetry first)
            try:
                data, addr = sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue  # ICMP from an earlier send to a closed port
            self.dest = addr
            self.bytes_in += len(data)
            out.append(data)
        return out


class TcpServerLink(Link):
    """TCP server on ``(host, port)``; one client at a time (a new client replaces the old),
    as ArduPilot SITL's serial0 on 5760 + 10 i."""

    kind = "tcp"

    def __init__(self, vehicles: list[int], parser: Any, host: str, port: int) -> None:
        super().__init__(vehicles, parser)
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind((host, port))
        srv.listen(4)
        srv.setblocking(False)
        self.server = srv
        self.conn: socket.socket | None = None
        self.out = bytearray()
        self.on_new_conn: Callable[[], None] | None = None

    def fileno_list(self) -> list[socket.socket]:
        return [self.server] + ([self.conn] if self.conn is not None else [])

    def send(self, buf: bytes) -> None:
        if self.conn is None:
            return
        if len(self.out) + len(buf) > _TCP_MAX_BUFFER:
            self.send_errors += 1
            return
        self.out += buf

    def flush(self) -> None:
        if self.conn is None or not self.out:
            return
        try:
            n = self.conn.send(self.out)
            self.bytes_out += n
            del self.out[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._drop_conn()

    def _drop_conn(self) -> None:
        if self.conn is not None:
            self.conn.close()
        self.conn = None
        self.out.clear()

    def on_readable(self, sock: socket.socket) -> list[bytes]:
        if sock is self.server:
            try:
                conn, _ = self.server.accept()
            except (BlockingIOError, InterruptedError):
                return []
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._drop_conn()
            self.conn = conn
            if self.on_new_conn is not None:
                self.on_new_conn()
            return []
        out = []
        while True:
            try:
                data = sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop_conn()
                break
            if not data:
                self._drop_conn()
                break
            self.bytes_in += len(data)
            out.append(data)
        return out

    def close(self) -> None:
        self._drop_conn()
        self.server.close()
