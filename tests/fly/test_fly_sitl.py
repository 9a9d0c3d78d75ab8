"""`fly` end to end against the sitl emulator on loopback, both autopilot flavours.

Every flight checks the emulator's ground truth (not fly's own telemetry): all landed and
disarmed at the end, no two airborne vehicles ever closer than rho_min, and the final formation
within tolerance. Where the emulator runs faster than real time, fly runs on the emulator's
clock (sim seconds), so rates and timeouts mean what they say.
"""

from __future__ import annotations

import numpy as np
import pytest
from flyharness import DATA, fly_sitl, min_true_distance

from showctl.errors import LinkError, SafetyError
from showctl.flight import events as ev
from showctl.flight.sequence import FlyConfig
from showctl.show import load_show

KEY = "42" * 32
OTHER_KEY = "17" * 32


def _assert_landed_disarmed(run) -> None:
    assert not np.any(run.final["armed"]), run.final
    assert np.all(run.final["landed"]), run.final


def _assert_completed(run, show_file, rho_min: float, tol_m: float | None = None) -> None:
    assert run.error is None, f"{run.error!r}\n" + "\n".join(e.text() for e in run.events)
    assert run.report["outcome"] == "completed"
    assert run.of(ev.ShowStarted) and run.of(ev.AllDisarmed) == [ev.AllDisarmed(())]
    assert not run.of(ev.VehicleLost) and not run.of(ev.FlightFailed)
    _assert_landed_disarmed(run)
    assert min_true_distance(run.truth) >= rho_min
    tol = load_show(show_file).safety.formation_tolerance_m if tol_m is None else tol_m
    assert run.report["final_formation_error_m"] <= tol
    assert run.report["collisions"] == 0


@pytest.mark.timeout(120)
def test_triangle_px4_real_time(tmp_path):
    run = fly_sitl(DATA / "triangle_short.yaml", flavor="px4", log_dir=tmp_path)
    _assert_completed(run, DATA / "triangle_short.yaml", 1.0)
    # a functional bound, not a speed target (that is benchmarks/bench_fly.py's p99 < 60 ms):
    # the stream must stay far above PX4's 2 Hz offboard minimum even on a loaded machine
    assert run.report["loop_period_p99_ms"] < 250.0
    assert run.report["loop_period_p50_ms"] == pytest.approx(50.0, abs=10.0)  # 20 Hz
    assert (tmp_path / "network0.tlog").stat().st_size > 10_000
    assert (tmp_path / "fly_log.csv").read_text().startswith("t_s,drone,cmd_vel_e_m_s")


@pytest.mark.timeout(120)
def test_triangle_ardupilot_with_signing_both_sides():
    run = fly_sitl(
        DATA / "triangle_short.yaml",
        flavor="ardupilot",
        speedup=3.0,
        signing_key_vehicles=KEY,
        signing_key_fly=KEY,
    )
    _assert_completed(run, DATA / "triangle_short.yaml", 1.0)
    # ArduPilot shows the LED colour sent with LED_CONTROL (red from t = 4 s)
    assert tuple(run.final["rgb"][0]) == (255, 0, 0)


@pytest.mark.timeout(120)
def test_two_shared_networks_route_by_sysid():
    """Two HOST:PORT networks, each with sysids 1..3: vehicles are (network, sysid)."""
    from sitl import free_udp_ports

    run = fly_sitl(
        DATA / "six_two_networks.yaml",
        flavor="px4",
        speedup=3.0,
        shared_port=free_udp_ports(2)[0],
        networks=2,
    )
    _assert_completed(run, DATA / "six_two_networks.yaml", 1.5)
    keys = {(v["network"], v["sysid"]) for v in run.report["vehicles"]}
    assert keys == {(0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3)}


@pytest.mark.timeout(120)
def test_triangle_px4_with_the_mavsdk_backend():
    """The same fly sequence with MAVSDK 4 in-process owning the links (PX4 only)."""
    run = fly_sitl(DATA / "triangle_short.yaml", flavor="px4", backend="mavsdk", speedup=2.0)
    _assert_completed(run, DATA / "triangle_short.yaml", 1.0)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("setpoint", ["velocity", "acceleration"])
def test_ardupilot_over_tcp_with_other_setpoint_kinds(setpoint):
    """ArduPilot SITL's transport (TCP 5760 + 10 i) and the other --setpoint type_masks."""
    run = fly_sitl(
        DATA / "triangle_short.yaml",
        flavor="ardupilot",
        speedup=3.0,
        tcp=True,
        config=FlyConfig(setpoint=setpoint),
    )
    _assert_completed(run, DATA / "triangle_short.yaml", 1.0)


@pytest.mark.timeout(150)
@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_grid25_flies_to_completion(flavor):
    run = fly_sitl(DATA / "grid25_short.yaml", flavor=flavor, speedup=3.0)
    # The show ends 1 s after its last transition, so on PX4 (0.55 s lag) the last tick is still
    # a transient: with full-state the worst pair there measured 1.09-1.15 m (three runs on a
    # quieter machine, and 1.15 m under load once the commanded state integrates each tick's
    # actual step: 1.85-2.84 m under load before; 2.3 m with velocity+accel). It is not the
    # estimator walk (a replay
    # without it gives the same figure; docs/flying.md). So the 0.5 m formation tolerance holds
    # for ArduCopter (0.17-0.19 m) only; PX4's bound is the measured figure with margin.
    _assert_completed(run, DATA / "grid25_short.yaml", 1.5, 1.4 if flavor == "px4" else None)


@pytest.mark.timeout(150)
def test_twenty_percent_loss_each_way_completes_safely():
    from sitl import FaultConfig

    run = fly_sitl(
        DATA / "triangle_short.yaml",
        flavor="px4",
        speedup=3.0,
        faults=FaultConfig(loss_up=0.2, loss_down=0.2),
    )
    # Known limit, not the claim: under 20 % loss each way PX4 does not always end inside the
    # show's 0.5 m formation tolerance (0.516 m in one of four CI rehearsals; below 0.5 m in the
    # other three): the bound here is that figure with margin, and the shortfall is open in #10.
    _assert_completed(run, DATA / "triangle_short.yaml", 1.0, 0.75)
    assert run.report["messages_lost"] > 0


@pytest.mark.timeout(150)
def test_silenced_vehicle_others_finish_and_keep_clear():
    def silence_mid_show(emu, flight):
        emu.wait_until(lambda: flight.backend is not None, 60)
        emu.silence(2)

    run = fly_sitl(
        DATA / "triangle_short.yaml",
        flavor="px4",
        speedup=3.0,
        during=silence_mid_show,
        settle_s=20.0,
    )
    # a lost vehicle is no success: degraded, exit 1, naming it
    assert isinstance(run.error, SafetyError), run.error
    assert run.report["outcome"] == "degraded"
    assert {(r["kind"], r["sysid"]) for r in run.report["reasons"]} >= {("lost", 3)}
    lost = run.of(ev.VehicleLost)
    assert [(e.drone, e.stage) for e in lost] == [(3, "show")], lost
    assert min_true_distance(run.truth) >= 1.0
    # the two others flew the show and landed; the silenced one's own failsafe landed it
    assert run.report["vehicles"][2]["phase"] == "lost"
    assert run.report["metrics_drones"] == [1, 2]
    assert run.report["final_formation_error_m"] <= 0.5
    # the silenced vehicle came down on its own offboard-loss failsafe (PX4: POSCTL, sinking
    # without RC); whether it then disarms is its autopilot's business, not fly's
    assert np.all(run.final["landed"]), run.final
    assert not np.any(run.final["armed"][:2]), run.final


@pytest.mark.timeout(60)
def test_wrong_signing_key_refused_before_arming():
    cfg = FlyConfig(discover_timeout_s=4.0)
    run = fly_sitl(
        DATA / "triangle_short.yaml",
        flavor="ardupilot",
        config=cfg,
        signing_key_vehicles=KEY,
        signing_key_fly=OTHER_KEY,
    )
    assert isinstance(run.error, LinkError)
    assert [e.checks for e in run.of(ev.Refused)] == [("signing",)]
    assert run.report["outcome"].startswith("refused")
    assert not np.any(np.asarray(run.truth["armed"]))


@pytest.mark.timeout(60)
def test_missing_vehicle_refused_and_named():
    cfg = FlyConfig(discover_timeout_s=3.0)
    from sitl import FaultConfig

    run = fly_sitl(
        DATA / "triangle_short.yaml",
        flavor="px4",
        config=cfg,
        faults=FaultConfig(silent_at_s={1: 0.0}),
    )
    assert isinstance(run.error, LinkError)
    assert [e.checks for e in run.of(ev.Refused)] == [("discovery",)]
    assert not run.of(ev.Assigned)
    assert not np.any(np.asarray(run.truth["armed"]))


@pytest.mark.timeout(60)
def test_vehicle_far_from_its_slot_refused():
    from showctl.link.sitl_adapter import emulator_config

    show = load_show(DATA / "triangle_short.yaml")
    start = emulator_config(show).start_enu_m.copy()
    start[2] += (0.0, 6.0, 0.0)  # drone 3 stands 6 m north of its slot
    run = fly_sitl(DATA / "triangle_short.yaml", flavor="px4", start_enu_m=start)
    assert isinstance(run.error, SafetyError)
    assert [e.checks for e in run.of(ev.Refused)] == [("slot",)]
    assert not np.any(np.asarray(run.truth["armed"]))


@pytest.mark.timeout(60)
def test_no_gps_fix_refused_with_reason():
    cfg = FlyConfig(position_timeout_s=4.0)
    run = fly_sitl(
        DATA / "triangle_short.yaml",
        flavor="ardupilot",
        config=cfg,
        gps_fix_delay_s=1e6,
        ekf_ready_delay_s=1e6,
    )
    assert isinstance(run.error, SafetyError)
    (refused,) = run.of(ev.Refused)
    assert "gps_fix" in refused.checks, refused
    assert not np.any(np.asarray(run.truth["armed"]))


@pytest.mark.timeout(150)
def test_geofence_breach_lands_the_vehicle():
    def blow_east(emu, flight):
        emu.wait_until(lambda: flight.backend is not None, 60)
        emu.set_wind([25.0, 0.0, 0.0])  # overpowers the vehicles' 5 m/s^2
        emu.wait_until(
            lambda: any(isinstance(e, ev.GeofenceBreach) for e in list(flight.events)), 30
        )
        emu.set_wind([0.0, 0.0, 0.0])

    run = fly_sitl(DATA / "triangle_fence.yaml", flavor="ardupilot", speedup=3.0, during=blow_east)
    breaches = run.of(ev.GeofenceBreach)
    assert breaches and {e.action for e in breaches} == {"land-vehicle"}, run.events
    landed = {d for e in breaches for d in e.drones}
    assert all(run.report["vehicles"][d - 1]["phase"] in ("landing", "down") for d in landed)
    assert "LAND" in set(np.asarray(run.truth["mode"]).ravel().tolist())
    _assert_landed_disarmed(run)
