"""The emulator's batched paths give what the per-message paths give: the same bytes out
(LOCAL_POSITION_NED packed for many vehicles at once, CRC included, equal to pymavlink's) and the
same state after incoming setpoints (decoded with struct and applied together, equal to pymavlink's
parser and the per-message handler)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as apm
from pymavlink.dialects.v20 import common as mavc

from sitl import Emulator, EmulatorConfig, dispatch, inbound, telemetry
from sitl.wire import encoder, frames, pack

_STATE = (
    "sp_pos_enu_m", "sp_vel_enu_m_s", "sp_acc_enu_m_s2", "sp_use_pos", "sp_use_vel",
    "sp_use_acc", "sp_valid", "sp_timed", "braking", "yaw_sp_rad", "last_sp_t_s",
    "stream_start_t_s", "last_gcs_t_s", "takeoff_active",
)


def _emulator(flavor: str, n: int = 6) -> Emulator:
    emu = Emulator(EmulatorConfig(n_vehicles=n, flavor=flavor, base_port=30000, seed=3))
    rng = np.random.default_rng(5)
    emu.fleet.kin.pos_enu_m[:] = rng.normal(0.0, 20.0, (n, 3))
    emu.fleet.kin.vel_enu_m_s[:] = rng.normal(0.0, 2.0, (n, 3))
    emu.fleet.yaw_rad[:] = rng.uniform(-3, 3, n)
    emu.fleet.gps_ok[:] = True
    emu.fleet.ekf_ok[:] = True
    if flavor == "ardupilot":  # setpoints are taken in GUIDED only: half of them
        emu.fleet.mode[::2] = emu.flavor.mode_index("GUIDED")
        emu.fleet.takeoff_active[:] = True
    emu.t = 4.56
    return emu


def _setpoints(dialect) -> list[list[bytes]]:
    """Datagrams of setpoints (reads of several datagrams): every type_mask fly and others use,
    NaN fields, body and offset frames, a vehicle twice in one read, foreign targets."""
    packer = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    nan = float("nan")

    def sp(sysid, mask, pos=(1.0, 2.0, -3.0), vel=(0.5, -0.25, 0.1), acc=(0.0, 0.2, 0.0),
           yaw=0.7, frame=mavc.MAV_FRAME_LOCAL_NED, comp=1) -> bytes:
        m = dialect.MAVLink_set_position_target_local_ned_message(
            1234, sysid, comp, frame, mask, *pos, *vel, *acc, yaw, 0.0)
        b = bytes(m.pack(packer))
        packer.seq = (packer.seq + 1) & 0xFF
        return b

    read1 = [
        sp(1, 3072), sp(2, 0b110111000111), sp(3, 0b110000111111, yaw=nan),
        sp(4, 3576), sp(5, 0b111111111000, pos=(0.0, 0.0, 0.0)),
        sp(6, 3072, vel=(nan, 1.0, 0.0)),
    ]
    read2 = [
        sp(1, 0b110111111000), sp(1, 3072, pos=(5.0, 5.0, -5.0)),  # vehicle 1 twice
        sp(2, 0b0000_0000_0111) + sp(3, 3072, frame=mavc.MAV_FRAME_BODY_NED),  # one datagram
        sp(4, 3072, frame=mavc.MAV_FRAME_LOCAL_OFFSET_NED), sp(5, 3072, comp=7),
        sp(99, 3072), sp(6, 0xFFFF),
    ]
    return [read1, read2]


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_batched_setpoints_leave_the_state_of_the_per_message_path(flavor):
    dialect = mavc if flavor == "px4" else apm
    fast, ref = _emulator(flavor), _emulator(flavor)
    for emu in (fast, ref):
        emu._open_links()
    try:
        for read in _setpoints(dialect):
            link = fast.links[0]
            batch = inbound.SetpointBatch()
            assert inbound.usable(fast, link)
            for data in read:
                assert batch.take(fast, link, data)
            batch.flush(fast)
            link = ref.links[0]
            for data in read:
                for m in link.parser.parse_buffer(data) or []:
                    dispatch.receive(ref, link, m)
            fast.t += 0.7
            ref.t += 0.7
        for name in _STATE:
            a, b = getattr(fast.fleet, name), getattr(ref.fleet, name)
            assert np.array_equal(a, b, equal_nan=True), name
        assert fast.stats["msgs_in"] == ref.stats["msgs_in"] == 14
        assert fast.fleet.sp_valid.any() and (~fast.fleet.sp_valid).any()
    finally:
        for emu in (fast, ref):
            for link in emu.links:
                link.close()


def test_other_datagrams_are_left_to_pymavlink():
    emu = _emulator("px4")
    emu._open_links()
    try:
        link = emu.links[0]
        packer = mavc.MAVLink(None, srcSystem=255, srcComponent=190)
        good = bytes(mavc.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 3072, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0).pack(packer))
        hb = bytes(mavc.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(packer))
        broadcast = bytes(mavc.MAVLink_set_position_target_local_ned_message(
            0, 0, 1, 1, 3072, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0).pack(packer))
        corrupt = good[:20] + bytes([good[20] ^ 0xFF]) + good[21:]
        batch = inbound.SetpointBatch()
        for data in (hb, good + hb, broadcast, corrupt, good[:-1]):
            assert not batch.take(emu, link, data)
        assert not batch.rows and emu.stats["msgs_in"] == 0
        emu.batching = False
        assert not inbound.usable(emu, link)
    finally:
        for link in emu.links:
            link.close()


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_batched_local_position_bytes_equal_pymavlink(flavor):
    dialect = mavc if flavor == "px4" else apm
    emu = _emulator(flavor, n=9)
    emu.fleet.kin.vel_est_enu_m_s[3] = 0.0  # trailing zero bytes are trimmed
    emu.fleet.kin.pos_enu_m[4] = emu.start_enu_m[4]  # an all-zero position
    if flavor == "ardupilot":
        emu.fleet.ekf_ok[1] = False  # not reported before the EKF uses GPS
    idx = np.array([0, 1, 3, 4, 5, 8])
    emu.seq_out[idx] = [0, 7, 254, 255, 3, 100]
    rows, rec = telemetry.batch_local_pos(emu, idx)
    enc = encoder(mavc.MAVLink_local_position_ned_message)
    got = frames(enc, rec, emu.seq_out[rows], emu.sysid[rows])
    want_rows = [i for i in idx if telemetry.msg_local_pos(emu, int(i)) is not None]
    assert rows.tolist() == want_rows
    for i, buf in zip(rows.tolist(), got, strict=True):
        cls, args = telemetry.msg_local_pos(emu, i)
        ref = dialect.MAVLink(None, srcSystem=int(emu.sysid[i]), srcComponent=1)
        ref.seq = int(emu.seq_out[i])
        assert buf == bytes(cls(*copy.deepcopy(args)).pack(ref))
        assert buf == pack(emu.senders[i], cls, args, int(emu.seq_out[i]))
        m = dialect.MAVLink(None).parse_char(buf)
        assert m is not None and m.get_type() == "LOCAL_POSITION_NED"
