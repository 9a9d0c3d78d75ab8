"""Many datagrams per system call, and the MAVLink 2 CRC of many frames at once (numpy).

The link layer's vector path (:meth:`showctl.link.connection.Network.receive_many`) reads a
socket with one ``recvmmsg`` call per batch instead of one ``recvfrom`` per datagram, into a
preallocated ``(rows, ROW_BYTES)`` buffer, and sends a network's setpoints with one ``sendmmsg``;
both through ``ctypes`` on Linux. Elsewhere (or without those calls in the C library) the same
buffers are filled by a loop of ``recvfrom_into`` and drained by ``sendto``: the same bytes, only
slower. Autopilots send one MAVLink frame per UDP datagram (PX4's ``Mavlink::send_finish`` sends
each message as it is finalised; ArduPilot's ``mavlink_packetise`` cuts its UDP writes on packet
boundaries), so one row is one frame; rows that are not are handed to the per-packet path.

:func:`crc_rows` is CRC-16/MCRF4XX (MAVLink's X.25 CRC), table driven, one numpy step per byte
column over all frames still that long: the value pymavlink's ``x25crc`` (and ``fastcrc``) give.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import importlib.util
import os
import socket
import sys
from typing import Any

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import ardupilotmega as mav

ROW_BYTES = 2048
"""Bytes per receive row: a MAVLink 2 frame is at most 280; a longer datagram is truncated and
counted (``LinkCounters.truncated``) and goes the per-packet way with what was read."""

U8 = npt.NDArray[np.uint8]
I64 = npt.NDArray[np.int64]


def _crc_table() -> npt.NDArray[np.uint16]:
    """CRC-16/MCRF4XX byte table (reflected polynomial 0x8408): ``crc = (crc >> 8) ^ T[(crc ^
    byte) & 0xFF]`` is one step of pymavlink's ``x25crc.accumulate``."""
    t = np.zeros(256, dtype=np.uint16)
    for b in range(256):
        c = b
        for _ in range(8):
            c = (c >> 1) ^ 0x8408 if c & 1 else c >> 1
        t[b] = c
    return t


CRC_TABLE = _crc_table()

CRC_EXTRA = np.full(1 << 16, -1, dtype=np.int16)
"""Message id -> CRC_EXTRA of the ``ardupilotmega`` dialect (-1: unknown; ids from 65536 on are
unknown to the dialect too)."""
for _id, _cls in mav.mavlink_map.items():
    CRC_EXTRA[int(_id)] = int(_cls.crc_extra)
del _id, _cls


def _crc_table16() -> npt.NDArray[np.uint16]:
    """Two bytes per step: ``crc = T16[crc ^ (b0 | b1 << 8)]`` is two steps of :data:`CRC_TABLE`
    (the register is 16 bits wide, so after two bytes it depends only on that XOR)."""
    c = np.arange(1 << 16, dtype=np.uint16)
    for _ in range(2):
        c = (c >> 8) ^ CRC_TABLE[c & 0xFF]
    return c


CRC_TABLE16 = _crc_table16()


def crc_rows(buf: U8, rows: I64, end: I64, extra: npt.NDArray[np.int64]) -> npt.NDArray[np.uint16]:
    """MAVLink CRC of frames ``buf[rows[k], 1:end[k]]`` followed by the byte ``extra[k]``.

    Parameters
    ----------
    buf
        ``(R, W)`` frames, one per row, starting at column 0 (the magic byte, not in the CRC).
    rows
        ``(M,)`` rows to check.
    end
        ``(M,)`` column after each frame's last CRC'd byte (the frame's length less 2 for the CRC,
        less 13 more when it is signed).
    extra
        ``(M,)`` each message's CRC_EXTRA byte.

    Returns
    -------
    ``(M,)`` the CRC each frame should carry (low byte first on the wire).
    """
    m = len(rows)
    crc: np.ndarray = np.full(m, 0xFFFF, dtype=np.uint16)
    if m == 0:
        return crc
    fn = _compiled() if m >= COMPILED_FROM else None
    if fn is not None:
        fn(buf, rows.astype(np.int64), end.astype(np.int64), extra.astype(np.int64), CRC_TABLE,
           crc)  # fmt: skip
        return crc
    order = np.argsort(-end, kind="stable")  # longest first: each column is a prefix of rows
    e = end[order]
    top = int(e[0])
    cols = np.ascontiguousarray(buf[rows[order], :top].T)  # (top, M): one byte column per row
    alive = np.searchsorted(-e, -np.arange(top + 2), side="left")  # frames with end > j
    t1, t2 = CRC_TABLE, CRC_TABLE16
    j = 1
    while j < top:
        k1 = int(alive[j])
        k2 = int(alive[j + 1]) if j + 1 < top else 0
        if k2:  # frames with both bytes j and j + 1: one 16-bit step
            w = cols[j, :k2].astype(np.uint16) | (cols[j + 1, :k2].astype(np.uint16) << 8)
            crc[:k2] = t2.take(crc[:k2] ^ w)
        if k1 > k2:  # frames whose last byte is j
            c = crc[k2:k1]
            crc[k2:k1] = (c >> 8) ^ t1.take((c ^ cols[j, k2:k1]) & 0xFF)
        j += 2
    crc = (crc >> 8) ^ t1.take((crc ^ extra[order].astype(np.uint16)) & 0xFF)
    out = np.empty(m, dtype=np.uint16)
    out[order] = crc
    return out


_CRC_KERNEL: list[Any] = []
COMPILED_FROM = 64
"""Frames from which :func:`crc_rows` runs compiled: a handful of vehicles never pays numba's
first compilation (about a second, then cached on disk), a fleet's reads do."""
_HAVE_NUMBA = importlib.util.find_spec("numba") is not None


def _compiled() -> Any:
    """The compiled CRC loop (numba, cached on disk) unless ``SHOWCTL_KERNEL=numpy`` or numba is
    not installed (the kernels' switch, see :mod:`showctl.kernel`), else None (the numpy columns
    above)."""
    if os.environ.get("SHOWCTL_KERNEL", "") == "numpy" or not _HAVE_NUMBA:
        return None
    if not _CRC_KERNEL:
        import numba

        @numba.njit(cache=True, nogil=True)
        def crc_loop(buf, rows, end, extra, table, out):  # type: ignore[no-untyped-def]
            for k in range(rows.shape[0]):
                r = rows[k]
                c = np.uint16(0xFFFF)
                for j in range(1, end[k]):
                    c = (c >> np.uint16(8)) ^ table[(c ^ buf[r, j]) & 0xFF]
                c = (c >> np.uint16(8)) ^ table[(c ^ extra[k]) & 0xFF]
                out[k] = c

        _CRC_KERNEL.append(crc_loop)
    return _CRC_KERNEL[0]


# --- recvmmsg / sendmmsg ------------------------------------------------------------------------
class _IoVec(ctypes.Structure):
    _fields_ = [("iov_base", ctypes.c_void_p), ("iov_len", ctypes.c_size_t)]


class _MsgHdr(ctypes.Structure):
    _fields_ = [
        ("msg_name", ctypes.c_void_p),
        ("msg_namelen", ctypes.c_uint32),
        ("msg_iov", ctypes.c_void_p),
        ("msg_iovlen", ctypes.c_size_t),
        ("msg_control", ctypes.c_void_p),
        ("msg_controllen", ctypes.c_size_t),
        ("msg_flags", ctypes.c_int),
    ]


class _MMsgHdr(ctypes.Structure):
    _fields_ = [("msg_hdr", _MsgHdr), ("msg_len", ctypes.c_uint)]


_MSG_DONTWAIT = getattr(socket, "MSG_DONTWAIT", 0x40)
_MSG_TRUNC = getattr(socket, "MSG_TRUNC", 0x20)
_NAME_BYTES = 16  # struct sockaddr_in


def _libc() -> Any:
    if not sys.platform.startswith("linux") or os.environ.get("SHOWCTL_NO_MMSG"):
        return None
    try:
        lib = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        recv, send = lib.recvmmsg, lib.sendmmsg
    except (OSError, AttributeError):  # pragma: no cover - a C library without them
        return None
    recv.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_void_p]
    recv.restype = ctypes.c_int
    send.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int]
    send.restype = ctypes.c_int
    return lib


_LIBC = _libc()
HAVE_MMSG = _LIBC is not None
"""Whether ``recvmmsg``/``sendmmsg`` are used (Linux; ``SHOWCTL_NO_MMSG=1`` turns them off)."""


def _hdr_view(hdrs: Any, n: int) -> Any:
    """A numpy structured view of ``n`` ``struct mmsghdr`` (the fields the loops touch)."""
    m = _MsgHdr
    dt = np.dtype({
        "names": ["name", "namelen", "iov", "iovlen", "flags", "len"],
        "formats": ["<u8", "<u4", "<u8", "<u8", "<i4", "<u4"],
        "offsets": [m.msg_name.offset, m.msg_namelen.offset, m.msg_iov.offset,
                    m.msg_iovlen.offset, m.msg_flags.offset, _MMsgHdr.msg_len.offset],
        "itemsize": ctypes.sizeof(_MMsgHdr),
    })  # fmt: skip
    return np.frombuffer(memoryview(hdrs), dtype=dt, count=n)


class RecvBuffer:
    """``rows`` preallocated receive rows and their source addresses, filled by
    :meth:`fill` from one non-blocking UDP socket (AF_INET) at a time.

    Attributes
    ----------
    data
        ``(rows, ROW_BYTES)`` the datagrams, one per row from column 0.
    length
        ``(rows,)`` bytes of each datagram read (at most ``ROW_BYTES``).
    truncated
        ``(rows,)`` the datagram was longer than its row.
    addr_key
        ``(rows,)`` the source address as ``ipv4 << 16 | port`` (host order).
    """

    def __init__(self, rows: int = 1024) -> None:
        self.rows = rows
        self.data = np.zeros((rows, ROW_BYTES), dtype=np.uint8)
        self.length = np.zeros(rows, dtype=np.int64)
        self.truncated = np.zeros(rows, dtype=bool)
        self.addr_key = np.zeros(rows, dtype=np.int64)
        self._names = np.zeros((rows, _NAME_BYTES), dtype=np.uint8)
        if HAVE_MMSG:
            self._iov = (_IoVec * rows)()
            self._hdrs = (_MMsgHdr * rows)()
            base = self.data.ctypes.data
            names = self._names.ctypes.data
            for k in range(rows):
                self._iov[k].iov_base = base + k * ROW_BYTES
                self._iov[k].iov_len = ROW_BYTES
                h = self._hdrs[k].msg_hdr
                h.msg_name = names + k * _NAME_BYTES
                h.msg_iov = ctypes.addressof(self._iov[k])
                h.msg_iovlen = 1
            self._view = _hdr_view(self._hdrs, rows)
            self._hdr_base = ctypes.addressof(self._hdrs)
            self._hdr_size = ctypes.sizeof(_MMsgHdr)

    def fill(self, sock: socket.socket, start: int) -> int:
        """Read datagrams waiting on ``sock`` into rows ``start..``; returns how many (0: none
        waiting). Never blocks; an ICMP error left by an earlier send is skipped."""
        space = self.rows - start
        if space <= 0:
            return 0
        if HAVE_MMSG:
            return self._fill_mmsg(sock, start, space)
        return self._fill_loop(sock, start, space)

    def _fill_mmsg(self, sock: socket.socket, start: int, space: int) -> int:
        view = self._view
        view["namelen"][start:] = _NAME_BYTES
        fd = sock.fileno()
        ptr = self._hdr_base + start * self._hdr_size
        for _ in range(4):
            got = _LIBC.recvmmsg(fd, ptr, space, _MSG_DONTWAIT, None)
            if got >= 0:
                break
            err = ctypes.get_errno()
            if err in (errno.ECONNREFUSED, errno.EINTR):
                continue  # ICMP from an earlier send (harmless on UDP), or a signal: again
            return 0  # EAGAIN (nothing waiting) or a socket error: nothing read
        else:
            return 0
        if got == 0:
            return 0
        end = start + got
        hv = view[start:end]
        self.length[start:end] = np.minimum(hv["len"], ROW_BYTES)
        self.truncated[start:end] = (hv["flags"] & _MSG_TRUNC) != 0
        nm = self._names[start:end].astype(np.int64)
        ip = (nm[:, 4] << 24) | (nm[:, 5] << 16) | (nm[:, 6] << 8) | nm[:, 7]
        self.addr_key[start:end] = (ip << 16) | (nm[:, 2] << 8) | nm[:, 3]
        return int(got)

    def _fill_loop(self, sock: socket.socket, start: int, space: int) -> int:
        got = 0
        for k in range(start, start + space):
            try:
                n, addr = sock.recvfrom_into(self.data[k].data, ROW_BYTES)
            except BlockingIOError:
                break
            except ConnectionRefusedError:
                continue
            except OSError:
                break
            self.length[k] = n
            self.truncated[k] = n >= ROW_BYTES  # recvfrom_into cannot tell: a full row may be
            ip = int.from_bytes(socket.inet_aton(addr[0]), "big")
            self.addr_key[k] = (ip << 16) | addr[1]
            got += 1
        return got

    def row_bytes(self, k: int) -> bytearray:
        """Row ``k`` as the bytes read."""
        return bytearray(self.data[k, : int(self.length[k])].tobytes())


def addr_key(addr: Any) -> int:
    """``(host, port)`` of an IPv4 address as :attr:`RecvBuffer.addr_key` holds it (-1: not
    IPv4, e.g. a TCP endpoint's ``None``)."""
    if not isinstance(addr, tuple) or len(addr) < 2:
        return -1
    try:
        ip = int.from_bytes(socket.inet_aton(addr[0]), "big")
    except OSError:
        return -1
    return (ip << 16) | int(addr[1])


def key_addr(key: int) -> tuple[str, int]:
    """The ``(host, port)`` of an :func:`addr_key`."""
    return socket.inet_ntoa(int(key >> 16).to_bytes(4, "big")), int(key & 0xFFFF)


def send_many(sock: socket.socket, blob: U8, offsets: I64, lengths: I64, addr: tuple[str, int] |
              list[tuple[str, int]]) -> int:
    """Send datagrams ``blob[offsets[k] : offsets[k] + lengths[k]]`` from one UDP socket to
    ``addr`` (one for all, or one each); returns how many the kernel took (the rest are dropped,
    as a full buffer drops them: UDP is best effort). One ``sendmmsg`` call where available."""
    m = len(offsets)
    if m == 0:
        return 0
    addrs = [addr] * m if isinstance(addr, tuple) else addr
    if not HAVE_MMSG:
        mv = blob.data
        sent = 0
        for k in range(m):
            o = int(offsets[k])
            try:
                sock.sendto(mv[o : o + int(lengths[k])], addrs[k])
                sent += 1
            except (BlockingIOError, ConnectionRefusedError, OSError):
                pass
        return sent
    names = np.zeros((m, _NAME_BYTES), dtype=np.uint8)
    keys = np.array([addr_key(a) for a in addrs] if len(set(addrs)) > 1 else
                    [addr_key(addrs[0])] * m, dtype=np.int64)  # fmt: skip
    names[:, 0] = socket.AF_INET & 0xFF
    names[:, 1] = socket.AF_INET >> 8
    names[:, 2] = (keys >> 8) & 0xFF
    names[:, 3] = keys & 0xFF
    for b in range(4):
        names[:, 4 + b] = (keys >> (16 + 8 * (3 - b))) & 0xFF
    iov = (_IoVec * m)()
    hdrs = (_MMsgHdr * m)()
    base = blob.ctypes.data
    nbase = names.ctypes.data
    iov_base = ctypes.addressof(iov)
    isz = ctypes.sizeof(_IoVec)
    iv = np.frombuffer(memoryview(iov), dtype=np.dtype([("base", "<u8"), ("len", "<u8")]), count=m)
    iv["base"] = base + offsets
    iv["len"] = lengths
    hv = _hdr_view(hdrs, m)
    hv["name"] = nbase + np.arange(m, dtype=np.uint64) * _NAME_BYTES
    hv["namelen"] = _NAME_BYTES
    hv["iov"] = iov_base + np.arange(m, dtype=np.uint64) * isz
    hv["iovlen"] = 1
    fd = sock.fileno()
    done = 0
    hsz = ctypes.sizeof(_MMsgHdr)
    ptr = ctypes.addressof(hdrs)
    while done < m:
        got = _LIBC.sendmmsg(fd, ptr + done * hsz, m - done, _MSG_DONTWAIT)
        if got < 0:
            err = ctypes.get_errno()
            if err in (errno.EINTR, errno.ECONNREFUSED):
                continue
            done += 1  # this datagram is dropped (full buffer or an error): go on with the rest
            continue
        if got == 0:
            break
        done += got
    return done
