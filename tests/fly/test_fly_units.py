"""Placement (assignment, origin from the vehicles, takeoff waves) and the show-loop helpers."""

from __future__ import annotations

import numpy as np
import pytest

from showctl.flight.placement import (
    assign_by_distance,
    assign_statuses,
    assign_vehicles,
    origin_from_vehicles,
    takeoff_waves,
)
from showctl.flight.show_loop import TickClock, steer_setpoints
from showctl.frames import GeoOrigin
from showctl.show import load_show_dict
from showctl.vehicle_status import VehicleStatus


def _show(**over):
    doc = {
        "version": 1,
        "drones": 3,
        "formations": [{"t": 0, "offsets": [[0, 0], [10, 0], [5, 8]]}],
        "duration_s": 10,
        "altitude_m": 5,
    }
    doc.update(over)
    return load_show_dict(doc)


def test_assignment_is_optimal_and_reports_distances():
    slots = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    vehicles = np.array([[10.2, 0.1], [-0.3, 0.0], [5.0, 0.4], [50.0, 50.0]])  # one spare
    asg = assign_by_distance(vehicles, slots)
    assert asg.vehicle_of_drone.tolist() == [1, 2, 0]
    assert np.allclose(asg.distance_m, np.linalg.norm(vehicles[[1, 2, 0]] - slots, axis=1))


def test_fixed_sysids_first_then_nearest_and_unknown_positions_last():
    keys = [(0, 1), (0, 2), (0, 3), (0, 4)]
    xy = np.array([[0.0, 0.0], [np.nan, np.nan], [5.0, 0.0], [10.0, 0.0]])
    slots = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    asg = assign_vehicles(keys, xy, slots, [(0, 4), None, None])
    # drone 1 must fly sysid 4 (10 m away); the vehicle without a position gets no slot
    assert asg.vehicle_of_drone.tolist() == [3, 2, 0]
    assert asg.distance_m[0] == pytest.approx(10.0)


def test_statuses_are_assigned_by_position_like_fly():
    show = _show()
    st = [
        VehicleStatus(sysid=s, pos_show_m=np.array(p, float))
        for s, p in [(1, [10, 0, 0]), (2, [5, 8, 0]), (3, [0, 0, 0])]
    ]
    assert assign_statuses(show, st).tolist() == [2, 0, 1]


def test_origin_from_vehicles_puts_them_on_their_slots():
    show = _show()
    true = GeoOrigin(47.397742, 8.545594, 488.0, 0.0)
    slots = np.array(show.initial_enu_m, float)
    lat, lon, alt = true.show_to_geodetic(slots[[2, 0, 1]])  # sysid order != slot order
    geo = np.column_stack([lat, lon, alt])
    o = origin_from_vehicles(show, [(0, 1), (0, 2), (0, 3)], geo)
    back = np.asarray(o.geodetic_to_show(geo[:, 0], geo[:, 1], geo[:, 2]))
    assert back[:, :2] == pytest.approx(slots[[2, 0, 1], :2], abs=0.01)
    assert o.heading_deg == 0.0


def test_takeoff_waves_separate_close_slots_only():
    far = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]])
    assert takeoff_waves(far, 2.0).tolist() == [0, 0, 0]
    close = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [10.0, 0.0]])
    w = takeoff_waves(close, 1.5)
    assert w[0] != w[1] and w[1] != w[2] and w[3] == 0


def test_tick_clock_never_catches_up_after_an_overrun():
    c = TickClock(0.05, 100.0)
    assert c.tick(100.0) == 0.0
    assert c.done(100.0, 100.01) == pytest.approx(100.05)
    c.tick(100.05)
    assert c.done(100.05, 100.40) == pytest.approx(100.40)  # overrun: restart from now
    assert c.periods_s == [pytest.approx(0.05)] and len(c.work_s) == 2


def test_steering_climbs_straight_up_near_the_ground():
    pos = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 4.0]])
    target = np.array([[3.0, 0.0, 5.0], [3.0, 0.0, 5.0]])
    sp = steer_setpoints(
        pos,
        target,
        np.zeros(2),
        np.array([True, True]),
        climb_speed_m_s=1.5,
        max_horizontal_speed_m_s=8.0,
        min_nav_altitude_m=2.5,
    )
    v = sp.vel_enu_m_s
    assert v[0, :2].tolist() == [0.0, 0.0] and v[0, 2] == pytest.approx(1.5)
    assert v[1, 0] == pytest.approx(2.0) and v[1, 2] == pytest.approx(1.0)


class _Clocked:
    """A fleet's clock and poll (the poll advances the clock by its timeout)."""

    def __init__(self) -> None:
        self.t = 0.0
        self.polls = 0

    def clock(self) -> float:
        return self.t

    def poll(self, timeout_s: float = 0.0) -> int:
        self.t += timeout_s
        self.polls += 1
        return 0

    def status(self, key, origin):
        return key


def _live_gate(monkeypatch, findings_after):
    """A Flight-shaped object whose live checks return ``findings_after(polls)``."""
    import types

    from showctl.flight import sequence as sq

    fleet = _Clocked()
    monkeypatch.setattr(sq, "live_checks", lambda show, st, idx: findings_after(fleet.polls))
    flight = types.SimpleNamespace(fleet=fleet, origin=None, n=2, keys=[(0, 1), (0, 2)],
                                   show=None)
    flight._live_findings = types.MethodType(sq.Flight._live_findings, flight)
    return sq, flight, fleet


def test_last_live_check_waits_out_a_late_heartbeat_but_not_a_silent_vehicle(monkeypatch):
    from showctl.preflight.report import Finding

    late = Finding("heartbeat", (2,), None, 3.4, 3.0, "drone 2 (sysid 2): last heartbeat 3.4 s ago",
                   "s")
    # heard again after three polls (0.15 s): armed, no refusal
    sq, flight, fleet = _live_gate(monkeypatch, lambda k: [late] if k < 3 else [])
    sq.Flight._refuse_from_live_checks(flight, flight.keys, settle_s=sq.LATE_SETTLE_S)
    assert fleet.polls == 3
    # never heard again: refused after the wait, naming the drone
    sq, flight, fleet = _live_gate(monkeypatch, lambda k: [late])
    with pytest.raises(sq.RefusalError, match="drone 2 .*last heartbeat") as info:
        sq.Flight._refuse_from_live_checks(flight, flight.keys, settle_s=sq.LATE_SETTLE_S)
    assert info.value.checks == ("heartbeat",)
    assert fleet.t == pytest.approx(sq.LATE_SETTLE_S, abs=0.06)
    # anything else (here a vehicle off its slot) refuses at once, with no wait
    slot = Finding("slot", (1,), None, 2.0, 0.5, "drone 1: 2 m from its slot", "m")
    sq, flight, fleet = _live_gate(monkeypatch, lambda k: [late, slot])
    with pytest.raises(sq.RefusalError):
        sq.Flight._refuse_from_live_checks(flight, flight.keys, settle_s=sq.LATE_SETTLE_S)
    assert fleet.polls == 0


class _LossyStreams:
    """A fleet whose vehicles answer SET_MESSAGE_INTERVAL only from attempt ``answer_from``
    (the earlier attempts lost), and never when ``answer_from`` is None."""

    def __init__(self, answer_from: dict[int, int | None]) -> None:
        import types

        from pymavlink.dialects.v20 import ardupilotmega as mav

        from showctl.link.autopilots.registry import autopilot_for

        ap = autopilot_for(mav.MAV_AUTOPILOT_ARDUPILOTMEGA)
        self.t = 0.0
        self.answer_from = answer_from
        self.vehicles = {(0, s): types.SimpleNamespace(autopilot=ap, acks={}, name=lambda: "v")
                         for s in answer_from}
        self.fallbacks: dict[tuple[int, int], int] = {}
        self.asked: dict[tuple[int, int], set[int]] = {}

    def clock(self) -> float:
        return self.t

    def poll(self, timeout_s: float = 0.0) -> int:
        self.t += max(timeout_s, 0.01)
        return 0

    def set_message_interval(self, key, message_id, rate_hz, confirmation=0):
        from pymavlink.dialects.v20 import ardupilotmega as mav

        first = self.answer_from[key[1]]
        if rate_hz > 0 and first is not None and confirmation >= first:
            self.asked.setdefault(key, set()).add(message_id)
            self.vehicles[key].acks[mav.MAV_CMD_SET_MESSAGE_INTERVAL] = (
                mav.MAV_RESULT_ACCEPTED, self.t)

    def request_fallback_telemetry(self, key, loop_rate_hz):
        self.fallbacks[key] = self.fallbacks.get(key, 0) + 1
        return True


def test_telemetry_requests_outlast_a_lossy_link_and_repeat_the_fallback():
    """Every stream is asked until acknowledged (at 20 % loss each way an attempt goes
    unanswered 36 % of the time), whatever the commands' own retry count; a vehicle that never
    answers gets the unacknowledged fallback request three times."""
    from showctl.flight.discovery import (
        FALLBACK_REPEATS,
        TELEMETRY_RETRIES,
        CommandRetry,
        request_telemetry,
    )

    fleet = _LossyStreams({1: 0, 2: 6, 3: None})
    keys = sorted(fleet.vehicles)
    wanted = {r.message_id for r in fleet.vehicles[keys[0]].autopilot.telemetry(20.0)
              if r.rate_hz > 0}
    request_telemetry(fleet, keys, 20.0, CommandRetry(timeout_s=0.05, retries=3))
    assert TELEMETRY_RETRIES >= 6
    assert fleet.asked[(0, 1)] == wanted and fleet.asked[(0, 2)] == wanted  # the 7th try got it
    assert fleet.fallbacks == {(0, 3): FALLBACK_REPEATS}
