"""The flight's state machine without sockets: every phase, every fault, the fleet's stages.

Faults: lost (no position for lost_s), stale (older than stale_s), refused (arming denied: the
vehicle stays disarmed), geofence breach, abort and second abort.
"""

from __future__ import annotations

import dataclasses

import pytest

from showctl.flight.phases import (
    Action,
    FleetObservation,
    Observation,
    Phase,
    Stage,
    next_stage,
    step,
)
from showctl.link.autopilots.ardupilot import ArduCopter
from showctl.link.autopilots.px4 import PX4

PX4_P = PX4.profile
AP_P = ArduCopter.profile


def obs(stage: Stage = Stage.TAKEOFF, profile=PX4_P, **kw) -> Observation:
    if stage is Stage.SHOW:  # in the show a vehicle is in its offboard mode unless a test says
        kw.setdefault("offboard", True)
    return Observation(stage=stage, profile=profile, **kw)


# --- takeoff ----------------------------------------------------------------------------------
def test_pending_waits_for_its_wave():
    assert step(Phase.PENDING, obs(wave_open=False)) == (Phase.PENDING, Action.NONE)


def test_px4_streams_before_arming_then_arms_on_the_same_tick():
    # PX4 wants a setpoint stream for more than 1 s before OFFBOARD
    assert step(Phase.PENDING, obs(stream_s=0.0)) == (Phase.PENDING, Action.STREAM_ZERO)
    assert step(Phase.PENDING, obs(stream_s=1.0)) == (Phase.PENDING, Action.STREAM_ZERO)
    assert step(Phase.PENDING, obs(stream_s=1.6)) == (
        Phase.ARMING,
        Action.ARM | Action.STREAM_ZERO,
    )


def test_ardupilot_asks_for_guided_before_arming():
    assert step(Phase.PENDING, obs(profile=AP_P)) == (Phase.PENDING, Action.SET_OFFBOARD)
    assert step(Phase.PENDING, obs(profile=AP_P, offboard=True)) == (Phase.ARMING, Action.ARM)


def test_refused_arming_keeps_retrying_without_taking_off():
    for profile in (PX4_P, AP_P):
        phase, act = step(Phase.ARMING, obs(profile=profile, armed=False, offboard=True))
        assert phase is Phase.ARMING and Action.ARM in act
        assert not act & (Action.TAKEOFF | Action.STEER_START | Action.FLY)


def test_px4_armed_switches_to_offboard_then_climbs():
    phase, act = step(Phase.ARMING, obs(armed=True, offboard=False))
    assert phase is Phase.ARMING and act == Action.SET_OFFBOARD | Action.STREAM_ZERO
    assert step(Phase.ARMING, obs(armed=True, offboard=True)) == (
        Phase.CLIMB,
        Action.STEER_START,
    )


def test_ardupilot_armed_takes_off_by_command_until_height():
    a = obs(profile=AP_P, armed=True, offboard=True, height_agl_m=0.0)
    assert step(Phase.ARMING, a) == (Phase.TAKEOFF, Action.TAKEOFF)
    # climbing on its own: no resend above 0.3 m
    b = a._replace(height_agl_m=1.0)
    assert step(Phase.TAKEOFF, b) == (Phase.TAKEOFF, Action.NONE)
    c = a._replace(height_agl_m=4.6, takeoff_height_reached=True)
    assert step(Phase.TAKEOFF, c) == (Phase.CLIMB, Action.STEER_START)


def test_climb_ready_and_back():
    armed = dict(armed=True, offboard=True)
    assert step(Phase.CLIMB, obs(**armed)) == (Phase.CLIMB, Action.STEER_START)
    assert step(Phase.CLIMB, obs(at_start=True, **armed)) == (Phase.READY, Action.STEER_START)
    assert step(Phase.READY, obs(**armed)) == (Phase.READY, Action.STEER_START)
    assert step(Phase.READY, obs(off_start=True, **armed)) == (Phase.CLIMB, Action.STEER_START)


@pytest.mark.parametrize("phase", [Phase.ARMING, Phase.TAKEOFF, Phase.CLIMB, Phase.READY])
def test_lost_during_takeoff_is_commanded_to_land(phase):
    lost = obs(armed=True, position_age_s=3.5)
    assert step(phase, lost) == (Phase.LOST, Action.LAND)
    assert step(Phase.LOST, lost) == (Phase.LOST, Action.LAND)  # once a second, by the caller


def test_a_silent_vehicle_on_the_ground_is_not_lost():
    assert step(Phase.PENDING, obs(position_age_s=10.0, wave_open=False))[0] is Phase.PENDING


# --- show -------------------------------------------------------------------------------------
def test_ready_flies_the_show():
    assert step(Phase.READY, obs(Stage.SHOW, armed=True)) == (Phase.SHOW, Action.FLY)
    assert step(Phase.SHOW, obs(Stage.SHOW, armed=True)) == (Phase.SHOW, Action.FLY)


def test_stale_holds_and_leaves_consensus():
    s = obs(Stage.SHOW, armed=True, position_age_s=0.8)
    assert step(Phase.SHOW, s) == (Phase.SHOW, Action.HOLD)


def test_lost_in_the_show():
    s = obs(Stage.SHOW, armed=True, position_age_s=3.2)
    assert step(Phase.SHOW, s) == (Phase.LOST, Action.LAND)
    assert step(Phase.LOST, s) == (Phase.LOST, Action.LAND)


def test_geofence_breach_lands_the_vehicle():
    s = obs(Stage.SHOW, armed=True, geofence_breach=True)
    assert step(Phase.SHOW, s) == (Phase.LANDING, Action.LAND)
    # until the HEARTBEAT shows the landing mode, the land command is repeated
    assert step(Phase.LANDING, s) == (Phase.LANDING, Action.LAND)
    assert step(Phase.LANDING, s._replace(landing_mode=True)) == (
        Phase.LANDING,
        Action.NONE,
    )


def test_leaving_the_offboard_mode_mid_show_is_never_fought():
    """An RC/GCS override or the vehicle's own failsafe: MODE_LOST, never commanded again (no
    setpoint, mode, land or disarm) in the show, the hold and the landing."""
    s = obs(Stage.SHOW, armed=True, offboard=False)
    assert step(Phase.SHOW, s) == (Phase.MODE_LOST, Action.NONE)
    assert step(Phase.MODE_LOST, s._replace(offboard=True)) == (Phase.MODE_LOST, Action.NONE)
    assert step(Phase.MODE_LOST, obs(Stage.HOLD, armed=True)) == (Phase.MODE_LOST, Action.NONE)
    for kw in ({}, {"on_ground": True}, {"landing_mode": True, "on_ground": True}):
        assert step(Phase.MODE_LOST, obs(Stage.LAND, armed=True, **kw)) == (
            Phase.MODE_LOST,
            Action.NONE,
        )
    # lost wins: a silent vehicle's last mode says nothing
    lost = obs(Stage.SHOW, armed=True, offboard=False, position_age_s=3.2)
    assert step(Phase.SHOW, lost) == (Phase.LOST, Action.LAND)
    # a vehicle fly commanded to land (geofence) is not "mode lost"
    assert step(Phase.LANDING, s._replace(landing_mode=True)) == (Phase.LANDING, Action.NONE)


def test_a_stale_vehicle_is_not_judged_by_the_geofence():
    s = obs(Stage.SHOW, armed=True, geofence_breach=True, position_age_s=1.0)
    assert step(Phase.SHOW, s) == (Phase.SHOW, Action.HOLD)


# --- hold and land ----------------------------------------------------------------------------
@pytest.mark.parametrize("phase", [Phase.PENDING, Phase.ARMING, Phase.CLIMB, Phase.SHOW])
def test_hold_stops_every_armed_vehicle(phase):
    assert step(phase, obs(Stage.HOLD, armed=True)) == (phase, Action.HOLD)
    assert step(phase, obs(Stage.HOLD, armed=False)) == (phase, Action.NONE)


def test_hold_keeps_landing_the_lost():
    assert step(Phase.LOST, obs(Stage.HOLD, armed=True)) == (Phase.LOST, Action.LAND)
    assert step(Phase.LANDING, obs(Stage.HOLD, armed=True)) == (Phase.LANDING, Action.NONE)


@pytest.mark.parametrize("phase", [Phase.TAKEOFF, Phase.CLIMB, Phase.READY, Phase.SHOW])
def test_land_streams_until_the_landing_mode_shows(phase):
    air = obs(Stage.LAND, armed=True, on_ground=False)
    assert step(phase, air) == (Phase.LANDING, Action.LAND | Action.HOLD)
    seen = air._replace(landing_mode=True)
    assert step(Phase.LANDING, seen) == (Phase.LANDING, Action.NONE)
    assert step(Phase.LANDING, seen._replace(armed=False)) == (
        Phase.DOWN,
        Action.NONE,
    )


@pytest.mark.parametrize("phase", [Phase.PENDING, Phase.ARMING])
def test_armed_on_the_ground_is_disarmed(phase):
    assert step(phase, obs(Stage.LAND, armed=True)) == (phase, Action.DISARM)
    assert step(Phase.PENDING, obs(Stage.LAND, armed=False)) == (Phase.PENDING, Action.NONE)


def test_touched_down_in_the_landing_mode_but_armed_is_disarmed():
    """The autopilot's own auto-disarm may be off or slow: fly disarms what is on the ground."""
    down = obs(Stage.LAND, armed=True, landing_mode=True, on_ground=True)
    assert step(Phase.LANDING, down) == (Phase.LANDING, Action.DISARM)
    assert step(Phase.LANDING, down._replace(on_ground=False)) == (Phase.LANDING, Action.NONE)


def test_land_commands_a_lost_vehicle_without_a_stream():
    assert step(Phase.LOST, obs(Stage.LAND, armed=True, on_ground=False)) == (
        Phase.LOST,
        Action.LAND,
    )
    assert step(Phase.LOST, obs(Stage.LAND, armed=True, landing_mode=True))[0] is Phase.LOST


def test_done_does_nothing():
    for phase in Phase:
        assert step(phase, obs(Stage.DONE, armed=True))[1] == Action.NONE


# --- fleet stages: abort, second abort, geofence, end of show ---------------------------------
def test_takeoff_to_show_when_all_ready():
    assert next_stage(Stage.TAKEOFF, FleetObservation()) is Stage.TAKEOFF
    assert next_stage(Stage.TAKEOFF, FleetObservation(takeoff_done=True)) is Stage.SHOW


@pytest.mark.parametrize("stage", [Stage.TAKEOFF, Stage.SHOW])
def test_abort_holds_a_second_abort_lands_now(stage):
    assert next_stage(stage, FleetObservation(abort_level=1)) is Stage.HOLD
    assert next_stage(stage, FleetObservation(abort_level=2)) is Stage.LAND


def test_second_abort_during_the_hold_lands_at_once():
    held = FleetObservation(abort_level=1, abort_level_at_hold=1, stage_elapsed_s=0.1)
    assert next_stage(Stage.HOLD, held) is Stage.HOLD
    again = dataclasses.replace(held, abort_level=2)
    assert next_stage(Stage.HOLD, again) is Stage.LAND


def test_hold_ends_after_hold_s():
    o = FleetObservation(stage_elapsed_s=0.99, hold_s=1.0)
    assert next_stage(Stage.HOLD, o) is Stage.HOLD
    assert next_stage(Stage.HOLD, dataclasses.replace(o, stage_elapsed_s=1.0)) is Stage.LAND


def test_a_first_abort_after_the_show_ended_does_not_skip_the_hold():
    o = FleetObservation(abort_level=1, abort_level_at_hold=0, stage_elapsed_s=0.1)
    assert next_stage(Stage.HOLD, o) is Stage.HOLD


def test_show_ends_with_a_hold_and_land_all_lands_at_once():
    assert next_stage(Stage.SHOW, FleetObservation(show_t_s=5, duration_s=10)) is Stage.SHOW
    assert next_stage(Stage.SHOW, FleetObservation(show_t_s=10.01, duration_s=10)) is Stage.HOLD
    assert next_stage(Stage.SHOW, FleetObservation(geofence_land_all=True)) is Stage.LAND


def test_land_is_done_when_all_reachable_vehicles_are_disarmed():
    assert next_stage(Stage.LAND, FleetObservation()) is Stage.LAND
    assert next_stage(Stage.LAND, FleetObservation(all_disarmed=True)) is Stage.DONE
    assert next_stage(Stage.DONE, FleetObservation()) is Stage.DONE
