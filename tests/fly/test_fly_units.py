"""Pure helpers of the fly sequence: assignment, takeoff waves, geofence test, autopilot tables."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.fly import assign_by_distance, point_in_polygon, takeoff_waves
from showctl.link.autopilot import ArduCopterStrategy, PX4Strategy, strategy_for


def test_assignment_is_optimal_and_reports_distances():
    slots = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    vehicles = np.array([[10.2, 0.1], [-0.3, 0.0], [5.0, 0.4], [50.0, 50.0]])  # one spare
    idx, dist = assign_by_distance(vehicles, slots)
    assert idx.tolist() == [1, 2, 0]
    assert np.allclose(dist, np.linalg.norm(vehicles[idx] - slots, axis=1))


def test_takeoff_waves_separate_close_slots_only():
    far = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]])
    assert takeoff_waves(far, 2.0).tolist() == [0, 0, 0]
    close = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [10.0, 0.0]])
    w = takeoff_waves(close, 1.5)
    assert w[0] != w[1] and w[1] != w[2] and w[3] == 0


def test_point_in_polygon():
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    pts = np.array([[5.0, 5.0], [11.0, 5.0], [-0.1, 0.5], [9.9, 9.9]])
    assert point_in_polygon(pts, square).tolist() == [True, False, False, True]


def test_strategies_from_heartbeat_and_mode_tables():
    px4 = strategy_for(mav.MAV_AUTOPILOT_PX4)
    ap = strategy_for(mav.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert isinstance(px4, PX4Strategy) and isinstance(ap, ArduCopterStrategy)
    assert strategy_for(mav.MAV_AUTOPILOT_PX4, "ardupilot").name == "ardupilot"
    assert strategy_for(0).name == "unknown"
    # values read from the recorded traces' HEARTBEATs
    assert px4.mode_name(50593792) == "AUTO.LOITER"
    assert px4.is_offboard(393216) and px4.is_landing(100925440)
    assert px4.mode_name(196608) == "POSCTL"
    assert ap.is_offboard(4) and ap.is_landing(9) and ap.mode_name(9) == "LAND"
    assert ap.takeoff_by_command and not px4.takeoff_by_command
    assert px4.stream_before_offboard_s > 1.0  # PX4 wants a stream for more than 1 s
    ids = {r.message_id for r in px4.telemetry(20.0) if r.rate_hz > 0}
    assert mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED in ids
    off = {r.message_id for r in px4.telemetry(20.0) if r.rate_hz == 0}
    assert mav.MAVLINK_MSG_ID_ATTITUDE in off and not (ids & off)
