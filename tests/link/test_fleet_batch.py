"""The fleet's batched paths carry exactly what the per-message paths carry: setpoints packed for a
whole network at once are the bytes pymavlink packs (CRC and sequence numbers included), and
LOCAL_POSITION_NED decoded with struct gives pymavlink's values."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.link import messages as msgs
from showctl.link.connection import EndpointSpec, Network, frame_many, payload_dtype
from showctl.link.fleet import Fleet
from tests.link.test_fleet import _free_udp_port


class _Vehicles:
    """Sysids 1..n behind one UDP socket (a shared show network seen from the vehicles)."""

    def __init__(self, port: int, n: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(1.0)
        self.dest = ("127.0.0.1", port)
        self.packers = [mav.MAVLink(None, srcSystem=s, srcComponent=1) for s in range(1, n + 1)]

    def send(self, sysid: int, msg) -> bytes:
        p = self.packers[sysid - 1]
        data = bytes(msg.pack(p))
        p.seq = (p.seq + 1) & 0xFF
        self.sock.sendto(data, self.dest)
        return data

    def recv_all(self, count: int) -> list[bytes]:
        return [self.sock.recvfrom(4096)[0] for _ in range(count)]


def _fleet_with(n: int) -> tuple[Fleet, _Vehicles]:
    port = _free_udp_port()
    fleet = Fleet([Network(0, [EndpointSpec("udp", "127.0.0.1", port)])])
    veh = _Vehicles(port, n)
    for s in range(1, n + 1):
        veh.send(s, mav.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))
    end = time.monotonic() + 3.0
    while len(fleet.vehicles) < n and time.monotonic() < end:
        fleet.poll(0.02)
    assert len(fleet.vehicles) == n
    veh.sock.settimeout(0.05)  # drop the fleet's GCS heartbeats
    try:
        while True:
            veh.sock.recvfrom(4096)
    except TimeoutError:
        pass
    veh.sock.settimeout(1.0)
    return fleet, veh


@pytest.mark.timeout(20)
def test_batched_setpoints_are_the_bytes_pymavlink_packs():
    n = 5
    fleet, veh = _fleet_with(n)
    try:
        fleet._last_hb_sent = time.monotonic() + 60  # no GCS heartbeat in between
        net = fleet.networks[0]
        net._packer.seq = 253  # the sequence wraps inside the batch
        keys = fleet.keys()
        rng = np.random.default_rng(2)
        vel, acc, pos = (rng.normal(0, 3, (n, 3)) for _ in range(3))
        vel[1] = 0.0
        acc[:] = 0.0  # trailing zero bytes trimmed
        ref = mav.MAVLink(None, srcSystem=msgs.GCS_SYSID, srcComponent=msgs.GCS_COMPID)
        ref.seq = 253
        want = []
        for k, key in enumerate(keys):
            m = msgs.position_target_local_ned(
                key[1], vel_ned_m_s=vel[k], accel_ned_m_s2=acc[k],
                type_mask=msgs.SETPOINT_KINDS["velocity+accel"])
            want.append(bytes(m.pack(ref)))
            ref.seq = (ref.seq + 1) & 0xFF
        for k, key in enumerate(keys):
            m = msgs.position_target_local_ned(
                key[1], pos_ned_m=pos[k], vel_ned_m_s=vel[k], accel_ned_m_s2=acc[k],
                type_mask=msgs.TYPE_MASK_POS_VEL_ACCEL)
            want.append(bytes(m.pack(ref)))
            ref.seq = (ref.seq + 1) & 0xFF
        fleet.send_setpoints(keys, vel, acc, "velocity+accel")
        fleet.send_full_state(keys, pos, vel, acc)
        got = veh.recv_all(2 * n)
        assert got == want
        assert fleet.messages_sent() >= 2 * n
        parser = mav.MAVLink(None)
        assert all(parser.parse_char(g).get_type() == "SET_POSITION_TARGET_LOCAL_NED" for g in got)
    finally:
        fleet.close()
        veh.sock.close()


def test_frame_many_refuses_array_messages_and_matches_pymavlink_on_zero_payloads():
    with pytest.raises(ValueError):
        payload_dtype(mav.MAVLink_led_control_message)
    cls = mav.MAVLink_set_position_target_local_ned_message
    rec = np.zeros(2, dtype=payload_dtype(cls))
    out = frame_many(cls, rec, np.array([0, 1]), 255, 190)
    ref = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    for k, data in enumerate(out):
        ref.seq = k
        assert data == bytes(cls(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0).pack(ref))


@pytest.mark.timeout(20)
def test_local_position_decoded_with_struct_equals_pymavlink():
    n = 3
    fleet, veh = _fleet_with(n)
    try:
        sent = {}
        for s, vals in zip(range(1, n + 1), ([1.5, -2.25, -7.0, 0.5, 0.0, 0.0],
                                              [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                                              [1e3, 3.3, -0.1, -1.0, 2.0, 1e-3]), strict=True):
            m = mav.MAVLink_local_position_ned_message(1234, *vals)
            sent[s] = mav.MAVLink(None).decode(bytearray(veh.send(s, m)))
        end = time.monotonic() + 2.0
        while time.monotonic() < end and not np.isfinite(fleet.pos_t_s[:n]).all():
            fleet.poll(0.02)
        for key in fleet.keys():
            i, ref = fleet.vehicles[key].index, sent[key[1]]
            assert fleet.pos_ned_m[i].tolist() == [ref.x, ref.y, ref.z]
            assert fleet.vel_ned_m_s[i].tolist() == [ref.vx, ref.vy, ref.vz]
        assert fleet.networks[0].counters.decoded >= 2 * n
        assert fleet.messages_lost() == 0
    finally:
        fleet.close()
        veh.sock.close()


@pytest.mark.timeout(20)
def test_telemetry_decoded_with_struct_has_pymavlink_fields():
    port = _free_udp_port()
    net = Network(0, [EndpointSpec("udp", "127.0.0.1", port)])
    veh = _Vehicles(port, 1)
    try:
        msgs_in = [
            mav.MAVLink_heartbeat_message(2, 12, 217, 0x60000, 4, 3),
            mav.MAVLink_global_position_int_message(12, 473977419, 85455939, 488123, 5012, -3,
                                                    4, 0, 35999),
            mav.MAVLink_sys_status_message(1, 2, 3, 150, 15800, 1500, 87, 0, 0, 0, 0, 0, 0),
            mav.MAVLink_extended_sys_state_message(0, 2),
            mav.MAVLink_gps_raw_int_message(1, 3, 1, 2, 3, 70, 110, 12, 0, 10),
            mav.MAVLink_command_ack_message(400, 1, 0, 0, 255, 190),
        ]
        ref = [mav.MAVLink(None).decode(bytearray(veh.send(1, m))) for m in msgs_in]
        got = []
        end = time.monotonic() + 3.0
        while len(got) < len(ref) and time.monotonic() < end:
            for ep in net.endpoints:
                net.receive(ep, lambda s, m, raw: got.append(m), time.monotonic())
            time.sleep(0.01)
        assert len(got) == len(ref)
        for g, r in zip(got, ref, strict=True):
            assert g.get_type() == r.get_type()
            for name in r.ordered_fieldnames:
                assert getattr(g, name) == getattr(r, name), (r.get_type(), name)
        assert type(got[0]).__name__ == "StructMessage"
    finally:
        net.close()
        veh.sock.close()


@pytest.mark.timeout(20)
def test_gcs_heartbeat_is_4_hz_to_ardupilot_and_1_hz_to_px4():
    """ArduCopter's GCS failsafe counts only the ground station's HEARTBEATs (FS_GCS_TIMEOUT is
    twelve 0.25 s periods); PX4 gets 1 Hz (its failsafe fly sets is the setpoint stream's)."""
    from showctl.link.fleet import GCS_HEARTBEAT_PERIOD_S, GCS_HEARTBEAT_SLOW_EVERY

    port = _free_udp_port()
    now = [0.0]
    fleet = Fleet([Network(0, [EndpointSpec("udp", "127.0.0.1", port)])], clock=lambda: now[0])
    copter, px4 = _Vehicles(port, 2), _Vehicles(port, 2)  # sysid 1 and sysid 2, own sockets
    copter.send(1, mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3))
    px4.send(2, mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 0, 0, 3, 3))
    try:
        end = time.monotonic() + 3.0
        while len(fleet.vehicles) < 2 and time.monotonic() < end:
            fleet.poll(0.02)
        assert {v.autopilot.name for v in fleet.vehicles.values()} == {"ardupilot", "px4"}
        for _ in range(4 * GCS_HEARTBEAT_SLOW_EVERY):  # four seconds of the fleet's clock
            now[0] += GCS_HEARTBEAT_PERIOD_S
            fleet.poll(0.0)

        def gcs_heartbeats(v: _Vehicles) -> int:
            v.sock.settimeout(0.2)
            parser, n = mav.MAVLink(None), 0
            try:
                while True:
                    for m in parser.parse_buffer(v.sock.recvfrom(4096)[0]) or []:
                        n += m.get_type() == "HEARTBEAT" and m.type == mav.MAV_TYPE_GCS
            except TimeoutError:
                return n

        # the first poll's round went to both; then 16 more rounds: 4 Hz and 1 Hz
        assert gcs_heartbeats(copter) == 4 * GCS_HEARTBEAT_SLOW_EVERY + 1
        assert gcs_heartbeats(px4) == 4 + 1
    finally:
        copter.sock.close()
        px4.sock.close()
        fleet.close()
