"""The fast path of incoming setpoints: SET_POSITION_TARGET_LOCAL_NED decoded with ``struct`` and
applied to every vehicle of a read at once.

A ground station streams one setpoint per vehicle per tick (1000 vehicles at 20 Hz: 20 000
messages/s), which pymavlink's parser and the per-message handler cannot keep up with. A UDP
datagram made only of whole, unsigned MAVLink 2 frames of that message, each with a good CRC and
a single target vehicle, is taken here; anything else (and any link with signing, uplink loss or
latency, whose draws must stay in order) goes through pymavlink and :mod:`sitl.dispatch` as
before. The result is that of :func:`sitl.setpoints.on_setpoint_local` for each message in
arrival order (a test holds the two paths to the same state); frames other than LOCAL_NED are
handed to it one by one. Frames: local NED about each vehicle's boot point -> world ENU.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mavc

from sitl import setpoints
from sitl.flavors.base import Flavor, MaskResult
from sitl.wire import _mcrf4xx as _crc16

if TYPE_CHECKING:
    from sitl.emulator import Emulator
    from sitl.network import Link

_CLS = mavc.MAVLink_set_position_target_local_ned_message
MSG_ID = int(_CLS.id)
_SIZE = int(_CLS.unpacker.size)
_UNPACK = _CLS.unpacker.unpack
_EXTRA = bytes([int(_CLS.crc_extra)])
_PAD = bytes(_SIZE)
_PERM = [1, 0, 2]  # NED axis k -> ENU axis
_YAW_IGNORE = mavc.POSITION_TARGET_TYPEMASK_YAW_IGNORE


def usable(emu: Emulator, link: Link) -> bool:
    """Whether ``link``'s reads may take the fast path (UDP, unsigned, no uplink faults)."""
    return (emu.batching and _crc16 is not None and link.kind == "udp"
            and emu.cfg.signing_key is None
            and emu.cfg.faults.loss_up <= 0.0 and not emu.faults.has_delay)


class SetpointBatch:
    """Setpoints taken from the datagrams of one read, applied by :meth:`flush`."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, ...]] = []
        self.vehicle: list[int] = []

    def take(self, emu: Emulator, link: Link, data: bytes) -> bool:
        """Take ``data`` if it is made only of setpoint frames for single vehicles (True), else
        leave it whole to pymavlink (False). Counted as :func:`sitl.dispatch.deliver` does."""
        n = len(data)
        pos = 0
        found: list[tuple[int, tuple[float, ...]]] = []
        while pos < n:
            if n - pos < 12 or data[pos] != 0xFD or data[pos + 2] != 0:
                return False
            plen = data[pos + 1]
            end = pos + 12 + plen
            if (end > n or plen > _SIZE or data[pos + 7] != MSG_ID or data[pos + 8] != 0
                    or data[pos + 9] != 0):
                return False
            if _crc16(_EXTRA, _crc16(data[pos + 1:end - 2], 0xFFFF)) != (
                    data[end - 2] | (data[end - 1] << 8)):
                return False
            payload = data[pos + 10:end - 2]
            if plen < _SIZE:
                payload = payload + _PAD[plen:]
            row = _UNPACK(payload)
            if row[13] == 0:  # target_system 0 goes to every vehicle of the link
                return False
            found.append((link.by_sysid.get(row[13], -1), row))
            pos = end
        stats = emu.stats
        silent = emu.faults.silent_at_s
        t = emu.t
        last = emu.fleet.last_gcs_t_s
        for i, row in found:
            stats["msgs_in"] += 1
            if i < 0 or row[14] not in (0, 1) or silent[i] <= t:
                continue
            last[i] = t
            self.rows.append(row)
            self.vehicle.append(i)
        return True

    def flush(self, emu: Emulator) -> None:
        """Apply what was taken (in arrival order per vehicle), then forget it."""
        if not self.rows:
            return
        rows, veh = self.rows, self.vehicle
        self.rows, self.vehicle = [], []
        with emu.lock:
            idx = np.array(veh, dtype=np.int64)
            if len(np.unique(idx)) == len(idx):
                apply_rows(emu, idx, rows)
                return
            # a vehicle twice in one read: apply in rounds, each vehicle's k-th message in round k
            rank: dict[int, int] = {}
            rounds: list[list[int]] = []
            for r, i in enumerate(veh):
                k = rank.get(i, 0)
                rank[i] = k + 1
                if k == len(rounds):
                    rounds.append([])
                rounds[k].append(r)
            for sel in rounds:
                apply_rows(emu, idx[sel], [rows[r] for r in sel])


def _mask_result(emu: Emulator, key: tuple[int, int]) -> MaskResult:
    """The flavour's reading of a type_mask and the finiteness bits (cached: it is pure)."""
    cache: dict[tuple[int, int], MaskResult] = emu.__dict__.setdefault("_mask_cache", {})
    res = cache.get(key)
    if res is None:
        mask, bits = key
        fin = np.array([(bits >> b) & 1 for b in range(9)], dtype=bool)
        res = cache[key] = emu.flavor.read_setpoint(mask, fin[0:3], fin[3:6], fin[6:9])
    return res


def apply_rows(emu: Emulator, idx: np.ndarray, rows: list[tuple[float, ...]]) -> None:
    """:func:`sitl.setpoints.on_setpoint_local` for distinct vehicles ``idx`` at once; ``rows``
    the unpacked messages (wire order: time_boot_ms, x, y, z, vx, vy, vz, afx, afy, afz, yaw,
    yaw_rate, type_mask, target_system, target_component, coordinate_frame)."""
    fl, f, t = emu.flavor, emu.fleet, emu.t
    a = np.array(rows, dtype=float)
    local = a[:, 15] == mavc.MAV_FRAME_LOCAL_NED
    if not local.all():
        for r in np.flatnonzero(~local).tolist():  # other frames: the per-message handler
            setpoints.on_setpoint_local(emu, int(idx[r]), _message(rows[r]))
        idx, a = idx[local], a[local]
    if mavc.MAV_FRAME_LOCAL_NED not in fl.frames:
        return
    if type(fl).accepts_setpoints is not Flavor.accepts_setpoints:
        ok = np.array([fl.accepts_setpoints(emu, i) for i in idx.tolist()], dtype=bool)
        idx, a = idx[ok], a[ok]
    m = len(idx)
    if m == 0:
        return
    gap = t - f.last_sp_t_s[idx] > setpoints.STREAM_GAP_S
    f.stream_start_t_s[idx[gap]] = t
    f.last_sp_t_s[idx] = t
    vals = a[:, 1:10]
    fin = np.isfinite(vals)
    bits = fin.astype(np.int64) @ (1 << np.arange(9))
    masks = a[:, 12].astype(np.int64)
    res = [_mask_result(emu, key) for key in zip(masks.tolist(), bits.tolist(), strict=True)]
    valid = np.array([r.valid for r in res], dtype=bool)
    vals = np.nan_to_num(vals, nan=0.0, posinf=0.0, neginf=0.0)
    hooked = type(fl).on_setpoint is not Flavor.on_setpoint
    bad = idx[~valid]
    if len(bad):
        f.sp_valid[bad] = False
        f.braking[bad] = True
    good = idx[valid]
    if len(good):
        v = vals[valid]
        ned_to_enu = np.array([1.0, 1.0, -1.0])
        f.sp_pos_enu_m[good] = emu.start_enu_m[good] + v[:, [1, 0, 2]] * ned_to_enu
        f.sp_vel_enu_m_s[good] = v[:, [4, 3, 5]] * ned_to_enu
        f.sp_acc_enu_m_s2[good] = v[:, [7, 6, 8]] * ned_to_enu
        rg = [r for r, ok in zip(res, valid.tolist(), strict=True) if ok]
        use_pos = np.array([r.use_pos for r in rg], dtype=bool)
        f.sp_use_pos[good] = use_pos[:, _PERM]
        f.sp_use_vel[good] = np.array([r.use_vel for r in rg], dtype=bool)[:, _PERM]
        f.sp_use_acc[good] = np.array([r.use_acc for r in rg], dtype=bool)[:, _PERM]
        f.sp_valid[good] = True
        f.sp_timed[good] = ~use_pos.all(axis=1)
        f.braking[good] = False
        ag = a[valid]
        yaw = ag[:, 10]
        take = ((masks[valid] & _YAW_IGNORE) == 0) & np.isfinite(yaw)
        f.yaw_sp_rad[good[take]] = yaw[take]
    if hooked:
        for i, ok in zip(idx.tolist(), valid.tolist(), strict=True):
            fl.on_setpoint(emu, i, valid=ok)


def _message(row: tuple[float, ...]) -> SimpleNamespace:
    """The fields :func:`sitl.setpoints.on_setpoint_local` reads, from an unpacked row."""
    names = _CLS.ordered_fieldnames
    return SimpleNamespace(**dict(zip(names, row, strict=True)))


__all__ = ["MSG_ID", "SetpointBatch", "apply_rows", "usable"]
