"""fly's ground-station HEARTBEAT across a TCP reconnect, and the GCS failsafe timeout.

ArduCopter's GCS failsafe fires after FS_GCS_TIMEOUT s without a ground-station HEARTBEAT. A short
TCP drop can swallow one or two of fly's HEARTBEATs: the fleet sends one at once on the
reconnect, and FS_GCS_TIMEOUT is twelve HEARTBEAT periods (3 s at 4 Hz), so a drop the link
recovers from never looks like a lost ground station. A scripted ArduCopter on a real loopback
TCP socket, the fleet's clock injected (the reconnect backoff and the HEARTBEAT period both read
it).
"""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.flight.failsafe import (
    GCS_FAILSAFE_MIN_S,
    GCS_HEARTBEAT_S,
    LinkLossPolicy,
    firmware_parameters,
)
from showctl.link.connection import EndpointSpec, Network
from showctl.link.fleet import GCS_HEARTBEAT_PERIOD_S, Fleet


def _gcs_heartbeats(conn: socket.socket, parser: mav.MAVLink) -> int:
    """How many ground-station HEARTBEATs have arrived on ``conn`` (non-blocking read)."""
    n = 0
    while True:
        try:
            data = conn.recv(65536)
        except (BlockingIOError, TimeoutError):
            return n
        if not data:
            return n
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "HEARTBEAT" and msg.type == mav.MAV_TYPE_GCS:
                n += 1


def test_ardupilot_gcs_timeout_is_twelve_heartbeat_periods() -> None:
    assert GCS_HEARTBEAT_S == GCS_HEARTBEAT_PERIOD_S  # what the forecast assumes is what is sent
    assert GCS_FAILSAFE_MIN_S >= 12 * GCS_HEARTBEAT_S  # 0.2^12 at 20 % loss each way
    for action in ("land", "rtl"):
        p = firmware_parameters("ardupilot", LinkLossPolicy(action=action, timeout_s=1.0))
        assert p["FS_GCS_TIMEOUT"] == pytest.approx(GCS_FAILSAFE_MIN_S)
    long = firmware_parameters("ardupilot", LinkLossPolicy(action="rtl", timeout_s=5.0))
    assert long["FS_GCS_TIMEOUT"] == pytest.approx(5.0)


@pytest.mark.timeout(30)
def test_heartbeat_goes_out_at_once_after_a_tcp_reconnect() -> None:
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", 0))
    server.listen(2)
    server.settimeout(5.0)
    port = server.getsockname()[1]
    now = [100.0]
    fleet = Fleet([Network(0, [EndpointSpec("tcp", "127.0.0.1", port)])], flavor="ardupilot",
                  clock=lambda: now[0])
    conns: list[socket.socket] = []
    try:
        conn, _ = server.accept()
        conns.append(conn)
        conn.setblocking(False)
        vehicle = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        parser = mav.MAVLink(None)
        conn.sendall(vehicle.heartbeat_encode(
            mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
            mav.MAV_STATE_STANDBY).pack(vehicle))
        got = 0
        deadline = time.monotonic() + 5.0
        while not got and time.monotonic() < deadline:  # the vehicle heard, a HEARTBEAT back
            fleet.poll(0.02)
            got = _gcs_heartbeats(conn, parser)
            if not got:
                now[0] += GCS_HEARTBEAT_S
        assert got >= 1 and (0, 1) in fleet.vehicles
        sent_at = now[0]
        # 0.3 periods after that HEARTBEAT the vehicle's end drops the connection; fly reconnects
        now[0] += 0.3 * GCS_HEARTBEAT_S
        conn.close()
        server.setblocking(False)
        new: socket.socket | None = None
        deadline = time.monotonic() + 5.0
        while new is None and time.monotonic() < deadline:
            now[0] += 0.002
            fleet.poll(0.01)
            try:
                new, _ = server.accept()
            except BlockingIOError:
                continue
        assert new is not None, "fly did not reconnect"
        conns.append(new)
        new.setblocking(False)
        reconnected_at = now[0]
        assert reconnected_at - sent_at < 0.9 * GCS_HEARTBEAT_S  # inside the HEARTBEAT period
        got = 0
        deadline = time.monotonic() + 2.0
        while not got and time.monotonic() < deadline:  # the clock stands still: no period ends
            fleet.poll(0.02)
            got = _gcs_heartbeats(new, parser)
        assert got >= 1, "no HEARTBEAT on the reopened link before the period ended"
        assert any(n.kind == "reopened" for n in fleet.link_notes)
    finally:
        fleet.close()
        for c in conns:
            c.close()
        server.close()
