"""The link's vector path (many datagrams per call, CRC, routing and decoding as arrays) leaves a
fleet exactly as the per-packet path does, and its CRC is pymavlink's on every message kind."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav
from pymavlink.generator.mavcrc import x25crc

from showctl.link import batch as mb
from showctl.link.connection import EndpointSpec, Network
from showctl.link.fleet import Fleet
from tests.link.test_fleet import _free_udp_port


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_crc_rows_is_pymavlinks_crc_on_every_message_kind(kernel, monkeypatch):
    monkeypatch.setenv("SHOWCTL_KERNEL", kernel)
    rng = np.random.default_rng(7)
    ids = sorted(int(i) for i in mav.mavlink_map)
    frames = np.zeros((len(ids) * 2, 300), dtype=np.uint8)
    end = np.zeros(len(ids) * 2, dtype=np.int64)
    extra = np.zeros(len(ids) * 2, dtype=np.int64)
    want = []
    for r, mid in enumerate([i for i in ids for _ in range(2)]):
        cls = mav.mavlink_map[mid]
        assert mb.CRC_EXTRA[mid] == cls.crc_extra
        n = int(rng.integers(1, 256)) if r % 2 else cls.unpacker.size  # trimmed or whole
        frame = bytes([0xFD, n, 0, 0, r & 0xFF, 3, 1, mid & 0xFF, (mid >> 8) & 0xFF, mid >> 16])
        frame += rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        frames[r, : len(frame)] = np.frombuffer(frame, dtype=np.uint8)
        end[r], extra[r] = len(frame), cls.crc_extra
        acc = x25crc(frame[1:])
        acc.accumulate(bytes([cls.crc_extra]))
        want.append(acc.crc)
    rows = rng.permutation(len(want))
    assert len(rows) >= mb.COMPILED_FROM
    got = mb.crc_rows(frames, rows, end[rows], extra[rows])
    assert got.tolist() == [want[r] for r in rows.tolist()]
    few = rows[: mb.COMPILED_FROM - 1]  # the numpy columns below the compiled path's size
    assert mb.crc_rows(frames, few, end[few], extra[few]).tolist() == [want[r] for r in few]
    assert int(mb.CRC_EXTRA[mav.MAVLINK_MSG_ID_HEARTBEAT]) == 50 and mb.CRC_EXTRA[65535] == -1


class _Sender:
    """Scripted vehicles behind one UDP socket, every datagram sent to several fleets."""

    def __init__(self, ports: list[int]) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dests = [("127.0.0.1", p) for p in ports]
        self.packers: dict[tuple[int, int], mav.MAVLink] = {}

    def frame(self, sysid: int, msg, compid: int = 1, skip: int = 0) -> bytes:
        p = self.packers.setdefault((sysid, compid), mav.MAVLink(None, sysid, compid))
        p.seq = (p.seq + skip) & 0xFF  # skip > 0: frames lost on the way (a sequence gap)
        data = bytes(msg.pack(p))
        p.seq = (p.seq + 1) & 0xFF
        return data

    def send(self, data: bytes) -> None:
        for d in self.dests:
            self.sock.sendto(data, d)


def _stream(tx: _Sender, first: bool) -> list[bytes]:
    """Datagrams of a mixed stream (vehicles 1..4 known after ``first``; 5 appears later)."""
    out = []
    hb = mav.MAVLink_heartbeat_message(2, mav.MAV_AUTOPILOT_PX4, 129, (4 << 16) | (3 << 24), 4, 3)
    for s in (1, 2, 3, 4) if first else (5, 2):
        out.append(tx.frame(s, hb))
    if first:
        return out
    for k in range(3):
        for s in (1, 2, 3, 4, 5):
            vals = [1.5 * s, -2.25, -7.0 + k, 0.5, 0.0, 0.0] if s != 3 else [0.0] * 6
            out.append(tx.frame(s, mav.MAVLink_local_position_ned_message(1000 + k, *vals),
                                skip=1 if (s == 2 and k == 1) else 0))
    out.append(tx.frame(1, mav.MAVLink_global_position_int_message(
        12, 473977419, 85455939, 488123, 5012, -3, 4, 0, 35999)))
    out.append(tx.frame(1, mav.MAVLink_sys_status_message(1, 2, 3, 150, 15800, 1500, 87, 0, 0, 0,
                                                          0, 0, 0)))
    out.append(tx.frame(2, mav.MAVLink_extended_sys_state_message(0, 2)))
    out.append(tx.frame(2, mav.MAVLink_gps_raw_int_message(1, 3, 1, 2, 3, 70, 110, 12, 0, 10)))
    out.append(tx.frame(3, mav.MAVLink_command_ack_message(400, 4, 0, 0, 255, 190)))
    out.append(tx.frame(3, mav.MAVLink_home_position_message(473977419, 85455939, 488000, 0, 0,
                                                             0, [1, 0, 0, 0], 0, 0, 0)))
    out.append(tx.frame(4, mav.MAVLink_statustext_message(4, b"PreArm: test", 0, 0)))
    out.append(tx.frame(4, mav.MAVLink_battery_status_message(
        0, 0, 0, 3000, [65535] * 10, 0, 0, 0, 77), skip=3))
    out.append(tx.frame(4, mav.MAVLink_local_position_ned_message(1, 9, 9, 9, 0, 0, 0), compid=2))
    out.append(tx.frame(4, mav.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0)))  # not decoded
    bad = bytearray(tx.frame(1, mav.MAVLink_local_position_ned_message(2, 0, 0, 0, 0, 0, 0)))
    bad[-1] ^= 0xFF
    out.append(bytes(bad))  # a bad CRC: changes nothing
    out.append(tx.frame(77, mav.MAVLink_local_position_ned_message(2, 0, 0, 0, 0, 0, 0)))  # foreign
    p1 = mav.MAVLink(None, 4, 1)
    p1.WIRE_PROTOCOL_VERSION = "1.0"
    out.append(bytes(mav.MAVLink_system_time_message(5, 6).pack(p1, force_mavlink1=True)))  # v1
    pair = tx.frame(1, mav.MAVLink_extended_sys_state_message(0, 3))
    pair += tx.frame(2, mav.MAVLink_extended_sys_state_message(0, 1))
    out.append(pair)  # two frames in one datagram
    out.append(b"\x00\x01garbage")
    for s in (1, 5):
        out.append(tx.frame(s, mav.MAVLink_local_position_ned_message(2000, s, 1, 2, 3, 4, 5)))
    return out


def _state(fleet: Fleet):
    """Everything the fleet knows, without clock readings."""
    rows = []
    for key in sorted(fleet.vehicles):
        v = fleet.vehicles[key]
        i = v.index
        rows.append((
            key, v.received, v.lost, dict(v.seq_last), v.custom_mode, v.base_mode,
            v.system_status, v.autopilot_id, v.lat_deg, v.lon_deg, v.alt_m, v.gps_fix_type,
            v.battery_pct, v.landed_state, v.home, {c: r for c, (r, _) in v.acks.items()},
            [(t.severity, t.text) for t in v.texts], v.signed, len(v.offset_samples),
            fleet.pos_ned_m[i].tolist(), fleet.vel_ned_m_s[i].tolist(),
            bool(np.isfinite(fleet.pos_t_s[i])),
        ))  # fmt: skip
    c = fleet.networks[0].counters
    counts = (c.packets, c.authenticated, c.decoded, c.bad_crc, dict(c.foreign),
              dict(c.signed_without_key))  # fmt: skip
    return rows, counts


@pytest.mark.timeout(30)
def test_vector_path_leaves_the_fleet_as_the_per_packet_path(monkeypatch):
    paths = [("packet", True), ("vector", True), ("vector", False)]
    fleets = []
    for path, mmsg in paths:
        net = Network(0, [EndpointSpec("udp", "127.0.0.1", _free_udp_port())])
        net.vector = path == "vector"
        fleets.append((Fleet([net]), mmsg))
    tx = _Sender([f.networks[0].endpoints[0].spec.port for f, _ in fleets])
    signed = mav.MAVLink(None, 2, 1)
    signed.signing.secret_key = b"k" * 32
    signed.signing.sign_outgoing = True
    try:
        for first in (True, False):
            data = _stream(tx, first)
            if not first:  # a signed frame while fly has no key: counted per sysid
                data.insert(3, bytes(mav.MAVLink_local_position_ned_message(
                    3, 1, 1, 1, 0, 0, 0).pack(signed)))
            for d in data:
                tx.send(d)
            time.sleep(0.2)  # all of it waiting: one read holds runs, odd rows, new vehicles
            for fleet, mmsg in fleets:
                monkeypatch.setattr(mb, "HAVE_MMSG", mmsg and mb._LIBC is not None)
                for _ in range(3):
                    fleet._last_hb_sent = time.monotonic() + 60  # no GCS heartbeat replies
                    fleet.poll(0.05)
        ref = _state(fleets[0][0])
        assert len(ref[0]) == 5 and ref[1][3] == 1 and ref[1][4] == {77: 1}  # bad CRC, foreign
        assert ref[0][3][2] == 3 and ref[0][0][2] == 1  # gaps: 3 skipped, the bad frame's seq
        assert ref[1][5] == {2: 1} and ref[0][3][3] == {1: 0, 2: 0}
        for fleet, _ in fleets[1:]:
            assert _state(fleet) == ref
    finally:
        for fleet, _ in fleets:
            fleet.close()
        tx.sock.close()


def test_recv_buffer_reads_many_datagrams_and_their_addresses(monkeypatch):
    rx_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx_sock.bind(("127.0.0.1", 0))
    rx_sock.setblocking(False)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.bind(("127.0.0.1", 0))
    try:
        for mmsg in (True, False):
            monkeypatch.setattr(mb, "HAVE_MMSG", mmsg and mb._LIBC is not None)
            buf = mb.RecvBuffer(8)
            sent = [bytes([k]) * (k + 1) for k in range(10)] + [b"x" * 3000]
            for d in sent:
                tx.sendto(d, rx_sock.getsockname())
            time.sleep(0.05)
            got = buf.fill(rx_sock, 2)  # rows 2..7: six datagrams now, the rest wait
            assert got == 6
            assert [buf.row_bytes(k) for k in range(2, 8)] == sent[:6]
            assert set(buf.addr_key[2:8].tolist()) == {mb.addr_key(tx.getsockname())}
            assert mb.key_addr(int(buf.addr_key[2])) == tx.getsockname()
            assert buf.fill(rx_sock, 0) == 5
            assert bytes(buf.row_bytes(4)) == b"x" * mb.ROW_BYTES
            assert buf.truncated[4] and not buf.truncated[3]
            assert buf.fill(rx_sock, 0) == 0
    finally:
        rx_sock.close()
        tx.close()
