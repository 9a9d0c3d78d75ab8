"""Fast MAVLink 2 framing for the emulator's outgoing messages.

pymavlink builds a message object and packs it in Python (~10 us a message); an emulator that
streams PX4's ~600 messages/s per vehicle spends most of its time there. :class:`Encoder` packs
straight from the constructor arguments with the dialect's own ``struct`` layout, CRC_EXTRA and the
C CRC (``fastcrc``, as pymavlink uses), and signs as pymavlink's ``sign_packet`` does. The bytes
are identical to pymavlink's (a test checks every message type the emulator sends).
"""

from __future__ import annotations

import hashlib
import struct
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mavc

_mcrf4xx: Any
try:  # the C CRC pymavlink itself prefers
    import fastcrc

    _mcrf4xx = fastcrc.crc16.mcrf4xx
except ImportError:  # pragma: no cover - pure Python fallback
    _mcrf4xx = None

_HEADER = struct.Struct("<BBBBBBBHB")
_CODES = {"B": "u1", "b": "i1", "H": "u2", "h": "i2", "I": "u4", "i": "i4", "Q": "u8",
          "q": "i8", "f": "f4", "d": "f8", "c": "S1", "s": "S1"}


def _dtype_fields(fmt: str) -> list[tuple[str, str]]:
    """Little-endian structured fields of a ``struct`` format such as ``<IffffffH3B``."""
    import re

    fields: list[tuple[str, str]] = []
    for count, code in re.findall(r"(\d*)([a-zA-Z])", fmt.lstrip("<")):
        k = int(count) if count else 1
        if code == "s":
            fields.append((f"f{len(fields)}", f"S{k}"))
            continue
        for _ in range(k):
            fields.append((f"f{len(fields)}", "<" + _CODES[code]))
    return fields
_CRC = struct.Struct("<H")
_SIGN = struct.Struct("<BQ")


def _crc(data: bytes) -> int:
    if _mcrf4xx is not None:
        return int(_mcrf4xx(data, 0xFFFF))
    crc = 0xFFFF
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


class Encoder:
    """Packs one message type from its constructor-order arguments.

    Parameters
    ----------
    cls
        A pymavlink ``MAVLink_*_message`` class of a v2.0 dialect.
    """

    def __init__(self, cls: type) -> None:
        import inspect

        self.cls = cls
        self.msg_id = int(cls.id)  # type: ignore[attr-defined]
        self.crc_extra = bytes([int(cls.crc_extra)])  # type: ignore[attr-defined]
        self.struct: struct.Struct = cls.unpacker  # type: ignore[attr-defined]
        names = list(cls.fieldnames)  # type: ignore[attr-defined]
        self.order = [names.index(f) for f in cls.ordered_fieldnames]  # type: ignore[attr-defined]
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # type: ignore[attr-defined]
        self.array = [lengths[names[k]] > 0 for k in self.order]
        params = list(inspect.signature(cls).parameters.values())
        self.defaults = [p.default for p in params]
        self.n_args = len(names)
        fmt = self.struct.format
        self.dtype = np.dtype(_dtype_fields(fmt if isinstance(fmt, str) else fmt.decode()))
        """Structured dtype of the untruncated payload (wire order), for :func:`frames`."""

    def payload(self, args: tuple[Any, ...]) -> bytes:
        """The untruncated payload."""
        if len(args) < self.n_args:
            args = tuple(args) + tuple(self.defaults[len(args):])
        vals: list[Any] = []
        for k, arr in zip(self.order, self.array, strict=True):
            v = args[k]
            if arr and not isinstance(v, (bytes, str)):
                vals.extend(v)
            elif isinstance(v, str):
                vals.append(v.encode())
            else:
                vals.append(v)
        return self.struct.pack(*vals)

    def frame(self, mav: Any, args: tuple[Any, ...], seq: int | None = None) -> bytes:
        """A complete MAVLink 2 frame from ``mav`` (its srcSystem, srcComponent, signing) with
        sequence number ``seq`` (None: ``mav.seq``).

        Does not advance any sequence counter (the caller does); advances the signing timestamp.
        """
        payload = self.payload(args).rstrip(b"\x00") or b"\x00"
        signing = mav.signing
        signed = bool(signing.sign_outgoing)
        header = _HEADER.pack(
            0xFD, len(payload), 1 if signed else 0, 0, mav.seq if seq is None else seq,
            mav.srcSystem, mav.srcComponent, self.msg_id & 0xFFFF, self.msg_id >> 16,
        )
        body = header + payload
        crc = _crc(body[1:] + self.crc_extra)
        out = body + _CRC.pack(crc)
        if signed:
            out += _SIGN.pack(signing.link_id, signing.timestamp)[:7]
            out += hashlib.sha256(signing.secret_key + out).digest()[:6]
            signing.timestamp += 1
        return out


Outgoing = tuple[type, tuple[Any, ...]]
"""An outgoing message: (message class, constructor arguments), packed by :func:`pack`."""


def out(cls: type, *args: Any) -> Outgoing:
    """The outgoing message ``cls(*args)``, not built yet (packed straight to bytes later)."""
    return cls, args


_ENCODERS: dict[type, Encoder] = {}


def encoder(cls: type) -> Encoder:
    """The (cached) encoder of a message class."""
    e = _ENCODERS.get(cls)
    if e is None:
        e = _ENCODERS[cls] = Encoder(cls)
    return e


def pack(mav: Any, cls: type, args: tuple[Any, ...], seq: int | None = None) -> bytes:
    """Frame ``cls(*args)`` from ``mav`` with sequence number ``seq`` (None: ``mav.seq``);
    falls back to pymavlink for anything unusual."""
    try:
        return encoder(cls).frame(mav, args, seq)
    except (struct.error, TypeError, ValueError):
        if seq is not None:
            mav.seq = seq
        return bytes(cls(*args).pack(mav))


def frames(enc: Encoder, payload: np.ndarray, seq: np.ndarray, sysid: np.ndarray,
           compid: int = 1) -> list[bytes]:
    """Unsigned MAVLink 2 frames of one message type for many senders at once.

    Parameters
    ----------
    enc
        The message type's :class:`Encoder`.
    payload
        ``(M,)`` records of ``enc.dtype`` (the untruncated payloads, wire order).
    seq, sysid
        ``(M,)`` each frame's sequence number and sender system id.

    The bytes are those of :meth:`Encoder.frame` (trailing zero bytes of each payload trimmed,
    CRC with CRC_EXTRA); a test holds them to pymavlink's.
    """
    m = len(payload)
    if m == 0:
        return []
    body = payload.view(np.uint8).reshape(m, -1)
    width = body.shape[1]
    nz = body != 0
    length = width - np.argmax(nz[:, ::-1], axis=1)
    length[~nz.any(axis=1)] = 1  # an all-zero payload keeps one byte
    full = np.zeros((m, 10 + width), dtype=np.uint8)
    full[:, 0] = 0xFD
    full[:, 1] = length
    full[:, 4] = seq
    full[:, 5] = sysid
    full[:, 6] = compid
    full[:, 7] = enc.msg_id & 0xFF
    full[:, 8] = (enc.msg_id >> 8) & 0xFF
    full[:, 9] = enc.msg_id >> 16
    full[:, 10:] = body
    blob = full.tobytes()
    view = memoryview(blob)
    stride = 10 + width
    extra = enc.crc_extra
    pack_crc = _CRC.pack
    out: list[bytes] = []
    append = out.append
    if _mcrf4xx is None:  # pragma: no cover - pure Python fallback
        for r, n in enumerate((10 + length).tolist()):
            b = blob[r * stride:r * stride + n]
            append(b + pack_crc(_crc(b[1:] + extra)))
        return out
    crc = _mcrf4xx
    for r, n in enumerate((10 + length).tolist()):
        start = r * stride
        append(blob[start:start + n]
               + pack_crc(crc(extra, crc(view[start + 1:start + n], 0xFFFF))))
    return out


__all__ = ["Encoder", "Outgoing", "encoder", "frames", "mavc", "out", "pack"]
