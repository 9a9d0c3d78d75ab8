"""The commanded state of ``--setpoint full-state`` (pure: no sockets, no emulator).

A vehicle model that follows its streamed setpoint a fixed lag late stands in for the
autopilot's position controller; the recorded PX4 lag (0.55 s) is the case that matters.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from showctl.control import controller_from_show
from showctl.control.law import LimitParams
from showctl.flight.commanded import (
    CommandedState,
    FullStateSender,
    FullStateSetpoints,
    clip_velocity,
    predict_measured,
    response_lags_s,
    trim_times_s,
)
from showctl.flight.show_loop import full_state_setpoints
from showctl.link.autopilots import ardupilot, px4
from showctl.show import load_show
from showctl.sim import simulate

DATA = Path(__file__).parents[1] / "data"
LIMITS = LimitParams(max_speed_m_s=3.0, max_accel_m_s2=2.0)


def test_a_stuck_vehicle_cannot_wind_the_commanded_state_up():
    cs = CommandedState(1, LIMITS, np.array([0.5]), 0.05, resync_m=2.0, resync_to_m=0.5)
    x = np.zeros((1, 3))
    v = np.zeros((1, 3))
    push = np.array([[2.0, 0.0, 0.0]])
    gaps = []
    for _ in range(400):  # 20 s of full thrust at a vehicle that does not move
        _, _, resynced = cs.sync(x, v, np.array([True]))
        if resynced.any():
            assert np.linalg.norm(cs.mismatch_m) == pytest.approx(0.5)
            assert np.allclose(cs.vel_m_s, v)
        cs.advance(push, x, v, np.zeros(3))
        cs.lead(push)
        gaps.append(float(np.linalg.norm(cs.pos_m - x)))
    assert max(gaps) < 2.0 + 3.0 * 0.55  # the bound, plus the lead of one lag at full speed
    assert cs.resyncs[0] >= 5
    # one tick's motion of the streamed (lead) setpoint beyond the bound: v dt + a L dt
    assert cs.max_mismatch_m <= 2.0 + 3.0 * 0.05 + 2.0 * 0.55 * 0.05 + 1e-9


def test_no_resync_inside_the_hysteresis_band():
    cs = CommandedState(2, LIMITS, resync_m=2.0, resync_to_m=0.5)
    x = np.zeros((2, 3))
    on = np.array([True, True])
    cs.sync(x, x, on)
    cs.lead(np.zeros((2, 3)))
    moved = np.array([[1.9, 0.0, 0.0], [2.1, 0.0, 0.0]])
    law_p, _, out = cs.sync(moved, x, on)  # the vehicles are not where they were sent
    assert out.tolist() == [False, True]
    assert cs.pos_m[0, 0] == pytest.approx(0.0) and cs.mismatch_m[0, 0] == pytest.approx(1.9)
    assert cs.pos_m[1, 0] == pytest.approx(1.6) and cs.mismatch_m[1, 0] == pytest.approx(0.5)
    # the law sees the mismatch through its low-pass (no jump at the re-sync)
    k = 1.0 - np.exp(-0.05 / cs.mismatch_tau_s)
    assert law_p[:, 0].tolist() == pytest.approx([1.9 * k, 2.1 * k])


def test_a_drone_leaving_the_show_restarts_from_its_measured_state():
    cs = CommandedState(1, LIMITS)
    cs.sync(np.zeros((1, 3)), np.zeros((1, 3)), np.array([True]))
    cs.advance(np.array([[1.0, 0, 0]]), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(3))
    cs.sync(np.zeros((1, 3)), np.zeros((1, 3)), np.array([False]))
    assert not cs.live[0] and np.isnan(cs.pos_m).all()
    x = np.array([[3.0, 4.0, 5.0]])
    law_p, law_v, _ = cs.sync(x, np.ones((1, 3)), np.array([True]))
    assert np.allclose(cs.pos_m, x) and np.allclose(cs.vel_m_s, 1.0)
    assert np.allclose(law_p, x) and np.allclose(law_v, 1.0)
    assert cs.resyncs[0] == 0


def test_commanded_velocity_stays_within_the_limits():
    cs = CommandedState(1, LimitParams(max_speed_m_s=3.0, max_accel_m_s2=2.0,
                                       max_vertical_speed_m_s=1.0), np.array([0.5]))
    z = np.zeros((1, 3))
    cs.sync(z, z, np.array([True]))
    for _ in range(200):
        cs.advance(np.array([[5.0, 5.0, 5.0]]), z, z, np.zeros(3))
    assert np.linalg.norm(cs.vel_m_s[0]) <= 3.0 + 1e-9
    assert abs(cs.vel_m_s[0, 2]) <= 1.0 + 1e-9
    _, lead_v = cs.lead(np.array([[2.0, 0.0, 0.0]]))
    assert np.linalg.norm(lead_v[0]) <= 3.0 + 1e-9
    assert np.allclose(clip_velocity(np.array([[0.0, 0.0, -4.0]]), LIMITS), [[0, 0, -3.0]])


def test_the_lead_extrapolates_by_the_lag_at_constant_acceleration():
    cs = CommandedState(1, LIMITS, np.array([0.4]))
    cs.sync(np.zeros((1, 3)), np.array([[1.0, 0, 0]]), np.array([True]))
    a = np.array([[0.5, 0.0, 0.0]])
    p, v = cs.lead(a)
    assert p[0, 0] == pytest.approx(1.0 * 0.4 + 0.5 * 0.5 * 0.16)
    assert v[0, 0] == pytest.approx(1.0 + 0.5 * 0.4)


def test_telemetry_age_is_compensated_up_to_a_bound():
    pos = np.zeros((3, 3))
    vel = np.tile([2.0, 0.0, 0.0], (3, 1))
    out = predict_measured(pos, vel, np.array([0.1, 5.0, 0.1]), np.array([False, False, True]))
    assert out[:, 0].tolist() == pytest.approx([0.2, 1.0, 0.0])


def test_a_biased_velocity_estimate_is_measured_and_added_to_the_stream():
    # the vehicle reports 0.3 m/s east while its position stands still: it flies on a biased
    # estimate, so it must be sent 0.3 m/s more to move as commanded
    cs = CommandedState(1, LIMITS, np.array([0.5]), 0.05)
    x = np.zeros((1, 3))
    v_rep = np.array([[0.3, 0.0, 0.0]])
    for _ in range(40):
        cs.sync(x, v_rep, np.array([True]))
        cs.advance(np.zeros((1, 3)), x, v_rep, np.zeros(3))
        _, v_sent = cs.lead(np.zeros((1, 3)))
    assert cs.bias_m_s[0].tolist() == pytest.approx([0.3, 0.0, 0.0], abs=1e-3)
    assert v_sent[0, 0] == pytest.approx(cs.vel_m_s[0, 0] + 0.3, abs=1e-3)


def test_the_autopilots_know_their_lag():
    assert px4.PX4.response_lag_s == pytest.approx(0.55)
    assert ardupilot.ArduCopter.response_lag_s == pytest.approx(0.1)
    lags = response_lags_s([px4.PX4(), ardupilot.ArduCopter(), object()])
    assert lags.tolist() == pytest.approx([0.55, 0.1, 0.0])
    trims = trim_times_s([px4.PX4(), ardupilot.ArduCopter(), object()])
    assert trims.tolist() == pytest.approx([1.0, 0.0, 0.0])


class _Fleet:
    """Records what the sender hands over (no sockets)."""

    def __init__(self, offsets):
        self.vehicles = {(0, i + 1): SimpleNamespace(offset_show_m=o) for i, o in
                         enumerate(offsets)}
        self.full = []
        self.velocity = []

    def send_setpoints(self, keys, vel, acc, kind):
        self.velocity.append((list(keys), vel.copy(), kind))

    def send_full_state(self, keys, pos, vel, acc):
        self.full.append((list(keys), pos.copy(), vel.copy(), acc.copy()))


def test_sender_maps_the_show_frame_into_each_vehicles_own_local_ned():
    # heading 90: show +x points south, show +y east; vehicle 1's local origin is at show (10, 0, 0)
    fleet = _Fleet([np.array([10.0, 0.0, 0.0]), None, np.zeros(3)])
    keys = list(fleet.vehicles)
    sender = FullStateSender(fleet, keys, 90.0)
    n = 3
    sp = FullStateSetpoints(
        pos_enu_m=np.array([[12.0, 1.0, 5.0], [0.0, 0.0, 5.0], [0.0, 0.0, 5.0]]),
        vel_enu_m_s=np.tile([1.0, 0.0, 0.0], (n, 1)),
        accel_enu_m_s2=np.tile([0.0, 1.0, 0.5], (n, 1)),
        cmd_pos_enu_m=np.zeros((n, 3)), cmd_vel_enu_m_s=np.zeros((n, 3)),
        full=np.array([True, True, False]), resynced=np.zeros(n, dtype=bool),
    )
    sender.send(sp, np.array([True, True, True]))
    # one call for the one full-state vehicle: vehicle 2 has no offset, vehicle 3 is held
    # (Fleet.send_full_state's type_mask 3072 messages are tests/link's)
    assert len(fleet.full) == 1
    keys_sent, p, v, a = fleet.full[0]
    assert keys_sent == [(0, 1)]
    # show (2, 1, 5) with heading 90: 2 m south, 1 m east, 5 m up
    assert p[0].tolist() == pytest.approx([-2.0, 1.0, -5.0])
    assert v[0].tolist() == pytest.approx([-1.0, 0.0, 0.0])
    assert a[0].tolist() == pytest.approx([0.0, 1.0, -0.5])
    held_keys, vel, kind = fleet.velocity[0]
    assert held_keys == [(0, 2), (0, 3)] and kind == "velocity" and not vel.any()


def test_both_fleets_carry_full_state_setpoints():
    # the one path for every backend: Fleet (MAVLink type_mask 3072) and MAVSDK's fleet (its
    # own full-state offboard setpoint) have the method FullStateSender calls
    from showctl.link.fleet import Fleet
    from showctl.link.mavsdk import MavsdkFleet

    assert callable(Fleet.send_full_state)
    assert MavsdkFleet.send_full_state is not Fleet.send_full_state  # its own offboard call
    fleet = _Fleet([np.zeros(3)])
    sp = FullStateSetpoints(np.array([[1.0, 2.0, 3.0]]), np.zeros((1, 3)), np.zeros((1, 3)),
                            np.zeros((1, 3)), np.zeros((1, 3)), np.array([True]),
                            np.array([False]))
    FullStateSender(fleet, list(fleet.vehicles), 0.0).send(sp, np.array([True]))
    assert fleet.full[0][1].tolist() == [[2.0, 1.0, -3.0]] and not fleet.velocity


def _fly_lagged(show_file: Path, lag_s: float, lead_s: float, *, barrier: bool = False,
                dt: float = 0.05, offset_m: np.ndarray | None = None, trim_s: float = 0.0,
                ) -> tuple[float, float, CommandedState]:
    """Fly ``show_file`` on vehicles whose state is their streamed setpoint ``lag_s`` late (plus
    ``offset_m`` ``(N, 3)``: where a vehicle settles off its setpoint); returns the max tracking
    error, the final formation error (m) and the commanded state."""
    show = load_show(show_file)
    ctrl = controller_from_show(show, True, dt_s=dt)
    n = show.n
    lift = np.array([0.0, 0.0, float(show.altitude_m)])
    cs = CommandedState(n, ctrl.params.limits, np.full(n, lead_s), dt,
                        barrier=ctrl.params.barrier if barrier else None, trim_tau_s=trim_s)
    x = np.asarray(show.initial_enu_m, float) + lift
    x[:, 2] = np.asarray(show.reference.h(0.0))[:, 2] + lift[2]
    delay = int(round(lag_s / dt))
    queue: deque[tuple[np.ndarray, np.ndarray]] = deque([(x.copy(), np.zeros((n, 3)))] * delay)
    v = np.zeros((n, 3))
    worst = 0.0
    on = np.ones(n, dtype=bool)
    steps = int(round(float(show.duration_s) / dt))
    for k in range(steps):
        t = k * dt
        err = x - (np.asarray(show.reference.h(t)) + lift)
        worst = max(worst, float(np.linalg.norm(err, axis=1).max()))
        sp = full_state_setpoints(cs, ctrl, show, t, x, v, np.zeros(n), dt, lift_m=lift,
                                  active=on, stale=~on)
        queue.append((sp.pos_enu_m.copy(), sp.vel_enu_m_s.copy()))
        x, v = queue.popleft()
        if offset_m is not None:
            x = x + offset_m
    dev = x - (np.asarray(show.reference.h(steps * dt)) + lift)
    final = float(np.max(np.linalg.norm(dev[:, None] - dev[None, :], axis=2)))
    return worst, final, cs


@pytest.mark.parametrize("show_name", ["trace_line_3.yaml", "trace_line_3_complete.yaml"])
def test_with_the_lead_a_lagging_vehicle_flies_what_simulate_predicts(show_name):
    show = load_show(DATA / show_name)
    predicted = simulate(show, dt_s=0.05, anchoring=True).metrics
    worst, final, cs = _fly_lagged(DATA / show_name, 0.55, 0.55)
    assert worst <= float(predicted.max_tracking_error_m) + 0.1
    assert final < 0.05
    assert not cs.resyncs.any()
    # the same vehicles without the lead: the law's loop runs 0.55 s behind
    worst_nolead, _, _ = _fly_lagged(DATA / show_name, 0.55, 0.0)
    assert worst_nolead > worst + 0.3


@pytest.mark.parametrize(("true_lag_s", "model_lag_s", "final_m"), [
    (0.4, 0.55, 0.05), (0.7, 0.55, 0.05),  # the lag known to +-0.15 s
    (1.0, 0.55, 0.25), (0.55, 0.1, 0.05),  # badly wrong: slower to settle, still no oscillation
])
def test_a_wrong_lag_model_still_tracks_within_half_a_metre(true_lag_s, model_lag_s, final_m):
    # the mismatch reaches the law only through its 1 s low-pass and the 1 s trim
    worst, final, cs = _fly_lagged(DATA / "trace_line_3_complete.yaml", true_lag_s, model_lag_s)
    assert worst < 0.5
    assert final < final_m
    assert not cs.resyncs.any()


def test_a_vehicle_settling_off_its_setpoint_is_trimmed_onto_it():
    # PX4's velocity-estimate bias leaves the vehicle b / kp behind its setpoint (0.2 m for a
    # 0.25 m/s bias): the ground's trim, not the vehicle, removes it
    off = np.array([[0.2, 0.0, 0.0], [-0.2, 0.1, 0.0], [0.0, -0.2, 0.0]])
    worst, final, cs = _fly_lagged(DATA / "trace_line_3_complete.yaml", 0.55, 0.55, offset_m=off,
                                   trim_s=1.0)
    assert final < 0.02
    assert np.allclose(cs.trim_m, -off, atol=0.02)
    assert worst < 0.3


def test_the_bias_estimate_uses_the_sample_times():
    from showctl.flight.commanded import VelocityBias

    vb = VelocityBias(2, tau_s=0.2)
    ok = np.array([True, True])
    v_rep = np.array([[0.3, 0.0, 0.0], [1.3, 0.0, 0.0]])  # biased by 0.3 m/s east, both
    x = np.zeros((2, 3))
    for k in range(60):  # drone 2 moves at 1 m/s; its sample repeats every other tick
        t = np.array([0.05 * k, 0.1 * (k // 2)])
        x[1, 0] = t[1] * 1.0
        b = vb.update(x, v_rep, t, ok)
    assert b[:, 0].tolist() == pytest.approx([0.3, 0.3], abs=1e-3)
    assert vb.update(x, v_rep, t, np.array([True, False]))[1].tolist() == [0.0, 0.0, 0.0]


def test_the_measured_state_barrier_keeps_the_antipodal_swap_apart():
    show = load_show(Path(__file__).parents[2] / "shows" / "antipodal_12_barrier.yaml")
    keep = float(show.controller.avoidance.rho_min)
    ctrl = controller_from_show(show, True, dt_s=0.05)
    assert ctrl.params.barrier is not None
    n, dt = show.n, 0.05
    lift = np.array([0.0, 0.0, float(show.altitude_m)])
    cs = CommandedState(n, ctrl.params.limits, np.full(n, 0.1), dt, barrier=ctrl.params.barrier)
    x = np.asarray(show.initial_enu_m, float) + lift
    v = np.zeros((n, 3))
    on = np.ones(n, dtype=bool)
    late: deque[tuple[np.ndarray, np.ndarray]] = deque([(x.copy(), v.copy())] * 2)
    closest = np.inf
    for k in range(int(round(20.0 / dt))):  # the vehicles: their streamed state, 2 ticks late
        sp = full_state_setpoints(cs, ctrl, show, k * dt, x, v, np.zeros(n), dt, lift_m=lift,
                                  active=on, stale=~on)
        late.append((sp.pos_enu_m.copy(), sp.vel_enu_m_s.copy()))
        x, v = late.popleft()
        d = np.linalg.norm(x[:, None] - x[None, :], axis=2) + np.eye(n) * 1e9
        closest = min(closest, float(d.min()))
    assert closest >= keep  # (the APF law alone comes to 0.90 m here)


def test_the_report_carries_what_simulate_predicts():
    from showctl.flight.report import FlyReport, predicted_figures

    show = load_show(DATA / "trace_line_3.yaml")
    pred = predicted_figures(show, anchored=True, dt_s=0.05)
    assert pred is not None
    # from the positions fly holds (the first formation's height), not from the ground
    assert pred.max_tracking_error_m is not None and pred.max_tracking_error_m < 0.05
    assert pred.final_formation_error_m is not None and pred.final_formation_error_m < 0.01
    d = FlyReport("completed", "s", 3, setpoint="full-state", predicted=pred).as_dict()
    assert d["setpoint"] == "full-state"
    assert d["predicted"]["max_tracking_error_m"] == pred.max_tracking_error_m
    assert set(d["predicted"]) == {"max_tracking_error_m", "final_formation_error_m",
                                   "time_to_formation_s", "mean_control_effort"}


# --- against the emulator's fitted flavours (real sockets, real time) -------------------------
# The 3-drone line -> triangle show of issue 14 (complete graph, 3 m/s, 2 m/s^2, anchored). Real
# stock firmware with velocity+accel: PX4 v1.16 SIH 2.17 m max tracking error, ArduCopter 4.7
# 0.38 m. The flavours were fitted to the recorded setpoint-mode traces (sitl/flavors/).

# The gate's closed-loop simulation is not what these tests are about (and with a show starting
# on the ground it flags the climb): the figures below are flown, not simulated.
_IGNORE = ("sim_speed", "mc_speed", "sim_accel", "mc_accel")


def _fly_emulator(flavor: str, setpoint: str, show: str = "trace_line_3_complete.yaml",
                  *, degraded_ok: bool = False, log_dir: Path | None = None):
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from flyharness import fly_sitl

    from showctl.flight.sequence import FlyConfig

    run = fly_sitl(DATA / show, flavor=flavor, log_dir=log_dir,
                   config=FlyConfig(setpoint=setpoint, ignore_checks=_IGNORE))
    assert run.report is not None and run.report["setpoint"] == setpoint
    if degraded_ok and run.report["outcome"] == "degraded":
        return run.report
    assert run.error is None, repr(run.error)
    return run.report


@pytest.fixture(scope="module", params=["px4", "ardupilot"])
def full_state_flight(request, tmp_path_factory):
    """One full-state flight of the issue's show per flavour, shared by the tests below: the
    flavour, the report and the fly log (``fly_log.npz``: data (T, N, C), its columns)."""
    folder = tmp_path_factory.mktemp(f"fs-{request.param}")
    rep = _fly_emulator(request.param, "full-state", log_dir=folder)
    log = np.load(folder / "fly_log.npz")
    return request.param, rep, log["data"], [str(c) for c in log["columns"]]


def _cols(data, columns, *names):
    return data[:, :, [columns.index(c) for c in names]]


@pytest.mark.timeout(240)
def test_full_state_tracks_within_half_a_metre_on_both_flavours(full_state_flight):
    _, rep, _, _ = full_state_flight
    assert rep["max_tracking_error_m"] < 0.5, rep
    assert rep["final_formation_error_m"] < 0.5, rep
    pred = rep["predicted"]
    assert pred["max_tracking_error_m"] < 0.05  # simulate's figure for the same show


@pytest.mark.timeout(240)
def test_the_show_starts_with_every_vehicle_at_its_start_position(full_state_flight):
    # ArduCopter's NAV_TAKEOFF used to leave the vehicles up to 0.4 m low at the first row
    from showctl.flight.sequence import START_TOLERANCE_M

    flavor, rep, data, cols = full_state_flight
    pos = _cols(data, cols, "pos_e_m", "pos_n_m", "pos_u_m")[0]
    ref = _cols(data, cols, "ref_e_m", "ref_n_m", "ref_u_m")[0]
    assert data[0, 0, cols.index("t_s")] < 0.1
    assert np.abs(pos[:, 2] - ref[:, 2]).max() < START_TOLERANCE_M, (flavor, pos - ref)
    # the first row is read up to one loop period after the last check
    assert np.linalg.norm(pos - ref, axis=1).max() < START_TOLERANCE_M + 0.05, (flavor, pos - ref)
    assert not [e for e in rep["events"] if e["type"] == "start_not_settled"]


@pytest.mark.timeout(240)
def test_the_log_carries_the_commanded_state(full_state_flight):
    flavor, rep, data, cols = full_state_flight
    # flying the show (Phase.SHOW) with a fresh position: a stale drone is held, its commanded
    # state restarted from its measured one when it is fresh again
    show = (data[:, :, cols.index("phase")] == 5) & (data[:, :, cols.index("position_age_s")]
                                                      <= 0.5)
    assert show.mean() > 0.9
    for axis in "enu":
        for col in (f"cmd_pos_{axis}_m", f"cmd_vel_{axis}_m_s"):
            assert np.isfinite(data[:, :, cols.index(col)][show]).all(), col
    pos = _cols(data, cols, "pos_e_m", "pos_n_m", "pos_u_m")
    cmd = _cols(data, cols, "cmd_pos_e_m", "cmd_pos_n_m", "cmd_pos_u_m")
    gap = np.linalg.norm(pos - cmd, axis=2)[show]
    assert gap.max() == pytest.approx(rep["max_command_error_m"], abs=1e-3)  # 4 decimals logged
    # the vehicle follows its commanded state within the flown tracking figure (typically:
    # measured PX4 median 0.17 m against 0.42 m, ArduCopter 0.015 against 0.18), and never
    # so far that a re-sync would pull the commanded state in (0.5-2 m: max 0.50 / 0.17 m)
    assert np.median(gap) < rep["max_tracking_error_m"], (flavor, np.median(gap))
    assert rep["max_command_error_m"] < 1.0, (flavor, rep["max_command_error_m"])
    assert rep["tracking_error_of"] == "measured position - reference"


@pytest.mark.timeout(240)
def test_velocity_accel_reproduces_the_px4_failure():
    # real PX4: 2.17 m max tracking error; the emulator's PX4 flavour must show the same order
    # (measured 1.20 m, and 0.92 m in a run of the whole suite on a loaded machine), at least
    # twice what full-state tracks (0.29-0.34 m on the same flavour and show)
    rep = _fly_emulator("px4", "velocity+accel", degraded_ok=True)
    assert rep["max_tracking_error_m"] > 0.7, rep
    # the formation never settles (real PX4: never within 0.5 m)
    assert rep["final_formation_error_m"] > 0.5, rep


def test_mavsdk_says_plainly_which_mode_it_cannot_carry():
    from typer.testing import CliRunner

    from showctl.cli import app
    from showctl.link.mavsdk import SETPOINT_MODES

    res = CliRunner().invoke(app, ["fly", str(DATA / "trace_line_3.yaml"), "--udp",
                                   "127.0.0.1:29999", "--backend", "mavsdk", "--setpoint",
                                   "velocity+accel"])
    out = res.output  # Click's runner mixes stderr into output: one line in all
    assert res.exit_code == 2, out
    assert "cannot carry --setpoint velocity+accel" in out and "Traceback" not in out
    assert len([ln for ln in out.splitlines() if ln.strip()]) == 1
    assert "full-state" in SETPOINT_MODES and "velocity+accel" not in SETPOINT_MODES


def test_the_flown_vs_simulated_line():
    from showctl.cli.fly_cmds import predicted_line

    doc = {"setpoint": "full-state", "max_tracking_error_m": 0.221,
           "final_formation_error_m": 0.07,
           "predicted": {"max_tracking_error_m": 0.0016, "final_formation_error_m": 0.0001}}
    assert predicted_line(doc) == (
        "flown vs simulate (full-state): max tracking error 0.22 m (simulate 0.00 m), "
        "final formation error 0.07 m (simulate 0.00 m)")
    assert predicted_line({"outcome": "refused"}) == ""


def _fly_late_ticks(periods_s: list[float], *, with_times: bool) -> float:
    """Fly the issue's show on vehicles that are their streamed setpoint 0.55 s late (by time),
    the loop ticking at the given periods in turn; returns the max tracking error, m."""
    show = load_show(DATA / "trace_line_3_complete.yaml")
    dt, lag = 0.05, 0.55
    ctrl = controller_from_show(show, True, dt_s=dt)
    n = show.n
    lift = np.array([0.0, 0.0, float(show.altitude_m)])
    cs = CommandedState(n, ctrl.params.limits, np.full(n, lag), dt)
    x = np.asarray(show.initial_enu_m, float) + lift
    x[:, 2] = np.asarray(show.reference.h(0.0))[:, 2] + lift[2]
    sent: list[tuple[float, np.ndarray, np.ndarray]] = [(-1e9, x.copy(), np.zeros((n, 3)))]
    v = np.zeros((n, 3))
    on = np.ones(n, dtype=bool)
    t, k, worst = 0.0, 0, 0.0
    while t < float(show.duration_s):
        late = [s for s in sent if s[0] <= t - lag]  # the vehicle: its setpoint, lag late
        x, v = late[-1][1], late[-1][2]
        worst = max(worst, float(np.linalg.norm(x - (np.asarray(show.reference.h(t)) + lift),
                                                axis=1).max()))
        sp = full_state_setpoints(cs, ctrl, show, t if with_times else k * dt, x, v,
                                  np.zeros(n), dt, lift_m=lift, active=on, stale=~on)
        sent.append((t, sp.pos_enu_m.copy(), sp.vel_enu_m_s.copy()))
        t += periods_s[k % len(periods_s)]
        k += 1
    return worst


def test_late_ticks_do_not_leave_the_commanded_state_behind_the_show_clock():
    # a loaded machine: the loop ticks at 50 then 150 ms (as fly did on 25 drones at speedup 3)
    regular = _fly_late_ticks([0.05], with_times=True)
    late = _fly_late_ticks([0.05, 0.15], with_times=True)
    assert late < regular + 0.15, (regular, late)
    # integrating one nominal period per tick instead falls behind the reference
    assert _fly_late_ticks([0.05, 0.15], with_times=False) > late + 0.5


def test_the_barrier_on_measured_states_gets_the_velocity_less_its_estimated_bias():
    """A vehicle reporting 0.3 m/s it does not fly (PX4's estimate walk): the measured-state
    filter predicts it with the bias taken out, not with the reported velocity."""
    seen: list[np.ndarray] = []

    class Recording:
        def filter(self, pos, vel, a, dt, fresh=None):
            seen.append(np.array(vel))
            return a

    cs = CommandedState(1, LIMITS, np.array([0.5]), 0.05)
    cs.filter = Recording()
    x = np.zeros((1, 3))
    v = np.array([[0.3, 0.0, 0.0]])  # reported; the position does not move
    for k in range(200):  # 10 s: the bias estimate settles on the 0.3 m/s
        cs.sync(x, v, np.array([True]), t_s=0.05 * k)
        cs.advance(np.zeros((1, 3)), x, v, np.zeros(3))
        cs.lead(np.zeros((1, 3)))
    assert np.linalg.norm(cs.bias_m_s[0] - v[0]) < 0.05
    assert np.linalg.norm(seen[-1][0]) < 0.05  # the filter saw ~0, not the reported 0.3 m/s
    assert np.linalg.norm(seen[0][0] - v[0]) < 1e-12  # before any estimate: as reported


def _replay_lossy_swap(flavor: str, seed: int, loss: float = 0.2, lat_s: float = 0.05,
                       old_filter: bool = False) -> float:
    """fly's full-state pipeline (the law, its filter, the commanded state and the filter on
    the measured states) against the emulator's fitted vehicle model (``sitl.vehicle.step`` with
    the flavour's loop constants and, PX4, its velocity-estimate walk), no sockets: 20 Hz loop,
    100 Hz physics, 20 Hz telemetry, ``loss`` and ``lat_s`` each way (a lost setpoint leaves the
    last one in force, as the emulator does), the latency fly would measure. Returns the true
    minimum distance of the antipodal swap, m. ``old_filter``: the measured-state filter with
    the law's parameters (the autopilot's lag, no tracking allowance), as before."""
    from showctl.control.safety import barrier_filter
    from showctl.flight.gate import FleetLimits, show_with_limits
    from showctl.sim.plant import VehicleResponse
    from sitl.flavors.ardupilot import ArduPilotFlavor
    from sitl.flavors.px4 import PX4Flavor
    from sitl.vehicle import Command, VehicleState, step

    rng = np.random.default_rng(seed)
    vp = (PX4Flavor if flavor == "px4" else ArduPilotFlavor).vehicle_defaults
    ap_ = px4.PX4 if flavor == "px4" else ardupilot.ArduCopter
    lead, trim = float(ap_.response_lag_s), float(ap_.position_trim_s)
    show = load_show(Path(__file__).parents[2] / "shows" / "antipodal_12_barrier.yaml")
    if flavor != "px4":  # the emulator's WPNAV_ACCEL 250 cm/s^2 lowers the show's limits
        show = show_with_limits(show, FleetLimits(max_horizontal_accel_m_s2=2.5))
    av, dt, n = show.controller.avoidance, 0.05, show.n
    resp = VehicleResponse(max(lead, av.lag_s), max(2 * lat_s + dt, av.latency_s), loss=loss)
    ctrl = controller_from_show(show, None, dt_s=dt, response=resp)
    assert ctrl.params.barrier is not None
    cs = CommandedState(n, ctrl.params.limits, np.full(n, lead), dt,
                        barrier=ctrl.params.barrier, trim_tau_s=np.full(n, trim))
    if old_filter:
        cs.filter = barrier_filter(ctrl.params.barrier, n)
    lift = np.array([0.0, 0.0, float(show.altitude_m)])
    x0 = np.asarray(show.initial_enu_m, float) + lift
    st = VehicleState(x0.copy(), np.zeros((n, 3)))
    cp, cv, ca = x0.copy(), np.zeros((n, 3)), np.zeros((n, 3))
    up: list[tuple[float, int, np.ndarray, np.ndarray, np.ndarray]] = []
    down: list[tuple[float, int, np.ndarray, np.ndarray]] = []
    seen_p, seen_v, seen_t = x0.copy(), np.zeros((n, 3)), np.zeros(n)
    next_tel = rng.uniform(0.0, 0.05, n)
    on, use = np.ones(n, dtype=bool), np.ones((n, 3), dtype=bool)
    best, k, dtp = np.inf, 0, 0.01
    for q in range(int(round(float(show.duration_s) / dtp)) + 1):
        t = q * dtp
        for e in [e for e in up if e[0] <= t + 1e-9]:
            cp[e[1]], cv[e[1]], ca[e[1]] = e[2], e[3], e[4]
        up = [e for e in up if e[0] > t + 1e-9]
        for d in [d for d in down if d[0] <= t + 1e-9]:
            seen_p[d[1]], seen_v[d[1]], seen_t[d[1]] = d[2], d[3], d[0]
        down = [d for d in down if d[0] > t + 1e-9]
        for i in np.flatnonzero(next_tel <= t + 1e-9):
            next_tel[i] += 0.05
            if rng.random() >= loss:  # LOCAL_POSITION_NED: the estimate (velocity biased)
                down.append((t + lat_s, int(i), st.pos_enu_m[i].copy(),
                             st.vel_enu_m_s[i] + st.bias_enu_m_s[i]))
        if t >= k * dt - 1e-9:
            sp = full_state_setpoints(cs, ctrl, show, k * dt, seen_p.copy(), seen_v.copy(),
                                      t - seen_t, dt, lift_m=lift, active=on, stale=~on)
            k += 1
            for i in range(n):
                if rng.random() >= loss:
                    up.append((t + lat_s, i, sp.pos_enu_m[i].copy(), sp.vel_enu_m_s[i].copy(),
                               sp.accel_enu_m_s2[i].copy()))
        st = step(st, Command(cp.copy(), cv.copy(), ca.copy(), use, use, use, on), dtp, vp,
                  drift_noise=rng.standard_normal((n, 2)))
        dd = np.linalg.norm(st.pos_enu_m[:, None] - st.pos_enu_m[None, :], axis=2)
        best = min(best, float((dd + np.eye(n) * 1e9).min()))
    return best


@pytest.mark.parametrize(("flavor", "seed"), [("px4", 4), ("ardupilot", 2)])
def test_the_lossy_swap_replayed_on_the_fitted_vehicles_keeps_rho_min(flavor, seed):
    """The measured-state filter predicts with no lag (the lead takes it out) and allows for the
    vehicles' tracking error: on the fitted vehicles through 20 % loss and 50 ms each way the
    swap keeps rho_min (seeds 0-4: PX4 1.279-1.911 m, ArduCopter 1.351-1.714 m over 0-2; with
    the law's parameters, as before, PX4 1.089-1.461 m, ArduCopter 1.159-1.428 m; the seeds
    given are the lowest)."""
    assert _replay_lossy_swap(flavor, seed) >= 1.0
