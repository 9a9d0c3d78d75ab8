"""Preflight findings name the key to change: a safety threshold or a vehicle limit."""

from __future__ import annotations

from showctl.preflight.static import reference_checks
from showctl.show import load_show_dict
from tests.authoring._shows import show_map

CLIMB = [{"t": 0, "offsets": [[0, 0], [6, 0]]},
         {"t": 10, "offsets": [[0, 0, 30], [6, 0, 30]]}]


def _messages(**extra: object) -> dict[str, str]:
    show = load_show_dict(show_map(CLIMB, 2, **extra))
    return {f.check: f.message for f in reference_checks(show).findings}


def test_vertical_speed_names_the_safety_threshold() -> None:
    msg = _messages()["vertical_speed"]
    assert ("safety.allowed_vertical_speed_m_s (the preflight threshold): raise it or lengthen "
            "the transition") in msg


def test_vertical_speed_names_the_vehicle_limit_when_it_is_lower() -> None:
    msgs = _messages(limits={"max_speed_m_s": 8, "max_vertical_speed_m_s": 1.5},
                     safety={"allowed_vertical_speed_m_s": 4})
    assert "limits.max_vertical_speed_m_s (the vehicle limit)" in msgs["vertical_speed"]


def test_separation_and_altitude_name_their_keys() -> None:
    close = [{"t": 0, "offsets": [[0, 0], [2, 0]]}]
    show = load_show_dict(show_map(close, 2, safety={"max_altitude_m": 4}))
    msgs = {f.check: f.message for f in reference_checks(show).findings}
    assert "safety.min_distance_m" in msgs["min_distance"]
    assert "raise safety.max_altitude_m" in msgs["altitude"]


def test_takeoff_landing_and_battery_name_their_keys() -> None:
    """Start and end slots side by side too close, and a flight longer than the battery: each
    message names the safety key (and what to change)."""
    from showctl.preflight.plan import battery_check, landing_check, takeoff_check

    close = [{"t": 0, "offsets": [[0, 0], [2, 0]]}, {"t": 10, "offsets": [[0, 0, 5], [2, 0, 5]]}]
    show = load_show_dict(show_map(close, 2, safety={"battery_flight_time_s": 5}))
    assert "safety.min_distance_m" in takeoff_check(show)[0].message
    assert "safety.min_distance_m" in landing_check(show)[0].message
    assert "safety.battery_flight_time_s" in battery_check(show)[0].message


def test_simulated_speed_line_says_vertical_when_the_vertical_speed_failed() -> None:
    """A sim_speed finding about the vertical speed: the summary line says vertical (it said
    'simulated max horizontal speed 3.28 m/s > 2 m/s' for the climb of the tutorial)."""
    from showctl.preflight.report import Finding, PreflightReport, check_lines

    f = Finding("sim_speed", (21,), 16.0, 3.28, 2.0,
                "simulated show: drone 21 vertical speed 3.28 m/s at t = 16.00 s (limit 2 m/s)",
                "m/s")
    rep = PreflightReport(show="x", checks=["sim_speed"], findings=[f])
    line = next(c for c in check_lines(rep) if c.check == "sim_speed")
    assert line.text().startswith("simulated max vertical speed 3.28 m/s > 2 m/s")


def test_simulated_flight_findings_name_the_key_that_bound() -> None:
    """The closed loop's speed and acceleration findings name the key to change, as the
    reference's do: the preflight threshold or the vehicle limit, whichever is lower."""
    from showctl.preflight.closed_loop import FlightStats, _findings

    st = FlightStats(min_distance_m=6.0, max_vertical_speed_m_s=3.0,
                     max_vertical_speed_at=(4.0, 1), max_horizontal_speed_m_s=1.0,
                     max_horizontal_speed_at=(4.0, 0), max_accel_m_s2=5.0,
                     max_accel_at=(2.0, 0))
    show = load_show_dict(show_map(CLIMB, 2))
    msgs = {f.check: f.message for f, _ in _findings(show, st, None, "simulated show")}
    assert "of safety.allowed_vertical_speed_m_s (the preflight threshold)" in msgs["sim_speed"]
    assert "vertical speed 3 m/s" in msgs["sim_speed"]
    # both 4 m/s^2 by default: on a tie the safety key is named
    assert "of safety.allowed_accel_m_s2 (the preflight threshold)" in msgs["sim_accel"]
    lowered = load_show_dict(show_map(CLIMB, 2, limits={"max_vertical_speed_m_s": 1.5}))
    msgs = {f.check: f.message for f, _ in _findings(lowered, st, 3, "trial 3")}
    assert "of limits.max_vertical_speed_m_s (the vehicle limit)" in msgs["mc_speed"]
