"""The barrier safety filter: its invariant, the shows that need it, the paper unchanged."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from showctl.control.adapter import controller_from_show
from showctl.control.safety import (
    DEFAULT_LAG_S,
    DEFAULT_LATENCY_S,
    BarrierFilter,
    SafetyThresholds,
    barrier_params,
    safety_thresholds,
)
from showctl.errors import ShowFileError
from showctl.geometry import chord_closest_approach
from showctl.preflight.closed_loop import closed_loop_checks
from showctl.show import Show, load_show, load_show_dict
from showctl.show.schema import AvoidanceModel
from showctl.sim import LaggedDoubleIntegratorBackend, Setpoints, VehicleResponse, simulate
from showctl.sim.loop import closed_loop
from showctl.sim.plant import loss_run_ticks, make_plant

SHOWS = Path(__file__).resolve().parents[2] / "shows"
A_MAX = 4.0
V_MAX = 8.0


def _fly_pack(
    pos: np.ndarray, vel: np.ndarray, *, lag: float, lat: float, dt: float, steps: int,
    seed: int, keep: float = 1.0,
) -> tuple[float, BarrierFilter]:
    """Drones attracted to one another at full acceleration (the worst nominal command),
    through the filter, on the lagged plant; returns the smallest distance flown (a lower
    bound in continuous time: chord minimum less its error bound)."""
    rng = np.random.default_rng(seed)
    n = pos.shape[0]
    filt = BarrierFilter(barrier_params(keep_m=keep, max_accel_m_s2=A_MAX, lag_s=lag,
                                        latency_s=lat), n)
    plant = LaggedDoubleIntegratorBackend(pos, vel, dt_s=dt, response=VehicleResponse(lag, lat))
    target = np.asarray(rng.integers(0, n, size=n))
    target = np.where(target == np.arange(n), (target + 1) % n, target)
    low = math.inf
    for k in range(steps):
        p, v = plant.states()
        if k % 20 == 0:  # change who chases whom now and then
            target = np.asarray((target + rng.integers(1, n, size=n)) % n)
            target = np.where(target == np.arange(n), (target + 1) % n, target)
        to = p[target] - p + rng.normal(0.0, 0.3, size=p.shape)
        u = A_MAX * to / np.linalg.norm(to, axis=1, keepdims=True)
        fast = np.linalg.norm(v, axis=1) > V_MAX
        vn = np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
        u = np.where(fast[:, None], -A_MAX * v / vn, u)
        a = filt.filter(p, v, u, dt)
        assert np.all(np.linalg.norm(a, axis=1) <= A_MAX * (1 + 1e-9))
        plant.send(Setpoints(a, v + a * dt))
        p1, _ = plant.states()
        i, j = np.triu_indices(n, 1)
        d = chord_closest_approach(p[i] - p[j], p1[i] - p1[j])
        low = min(low, float(d.min()) - 2.0 * A_MAX * dt * dt / 8.0)
    return low, filt


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 4),
    lag=st.sampled_from([0.0, 0.2, 0.5]),
    lat=st.floats(0.0, 0.15),
    dt=st.sampled_from([0.02, 0.05]),
    speed=st.floats(0.0, V_MAX),
)
def test_invariant_no_pair_below_rho_min_on_the_lagged_double_integrator(
    seed: int, n: int, lag: float, lat: float, dt: float, speed: float
) -> None:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-8.0, 8.0, size=(n, 3)) * np.array([1.0, 1.0, 0.3])
    d = rng.normal(size=(n, 3))
    vel = speed * d / np.linalg.norm(d, axis=1, keepdims=True)
    # the assumption: the start is in the safe set (all braking from here keeps rho_min)
    probe = BarrierFilter(barrier_params(keep_m=1.0, max_accel_m_s2=A_MAX, lag_s=lag,
                                         latency_s=lat), n)
    probe.filter(pos, vel, np.zeros((n, 3)), dt)
    assume(probe.initial_unsafe_pairs == 0)
    low, filt = _fly_pack(pos, vel, lag=lag, lat=lat, dt=dt, steps=int(round(3.0 / dt)),
                          seed=seed)
    assert low >= 1.0 - 1e-9
    assert filt.unresolved_pair_ticks == 0


def test_a_pack_of_eight_chasing_each_other_keeps_rho_min() -> None:
    rng = np.random.default_rng(3)
    pos = np.stack([np.cos(np.arange(8)), np.sin(np.arange(8)), np.zeros(8)], 1) * 6.0
    pos += rng.normal(0.0, 0.2, size=pos.shape)
    low, filt = _fly_pack(pos, np.zeros((8, 3)), lag=0.5, lat=0.1, dt=0.05, steps=200, seed=3)
    assert low >= 1.0
    assert filt.braking_drone_ticks > 0  # the filter had to act
    assert filt.unresolved_pair_ticks == 0


def test_at_rest_nothing_is_filtered() -> None:
    filt = BarrierFilter(barrier_params(keep_m=1.0, max_accel_m_s2=A_MAX), 3)
    pos = np.array([[0.0, 0, 0], [5, 0, 0], [0, 5, 0]])
    u = np.array([[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]])
    out = filt.filter(pos, np.zeros((3, 3)), u, 0.05)
    np.testing.assert_array_equal(out, u)
    assert filt.last is not None and not filt.last.braking.any()


def test_a_start_closer_than_keep_is_reported_and_not_made_worse() -> None:
    filt = BarrierFilter(barrier_params(keep_m=1.0, max_accel_m_s2=A_MAX, lag_s=0.0,
                                        latency_s=0.0), 2)
    pos = np.array([[0.0, 0, 0], [0.8, 0, 0]])
    toward = np.array([[A_MAX, 0, 0], [-A_MAX, 0, 0]])
    out = filt.filter(pos, np.zeros((2, 3)), toward, 0.05)
    assert filt.initial_unsafe_pairs == 1
    assert (out[1, 0] - out[0, 0]) >= 0.0  # not closing: no worse than braking (at rest)
    apart = -toward
    np.testing.assert_array_equal(filt.filter(pos, np.zeros((2, 3)), apart, 0.05), apart)


def test_a_stale_vehicle_is_an_obstacle_predicted_forward() -> None:
    def filt() -> BarrierFilter:
        return BarrierFilter(barrier_params(keep_m=1.0, max_accel_m_s2=A_MAX, lag_s=0.0,
                                            latency_s=0.0), 2)

    stale = np.array([True, False])
    # drone 1 flies at 6 m/s towards drone 2, stale and at rest 5.5 m ahead: drone 1 brakes
    f = filt()
    pos = np.array([[0.0, 0, 0], [5.5, 0, 0]])
    vel = np.array([[6.0, 0, 0], [0.0, 0, 0]])
    u = np.array([[A_MAX, 0, 0], [0.0, 0, 0]])
    out = f.filter(pos, vel, u, 0.05, fresh=stale)
    assert f.last is not None and f.last.braking[0] | f.last.turned[0]
    assert not (f.last.braking[1] or f.last.turned[1])
    assert out[0, 0] < A_MAX and np.array_equal(out[1], u[1])  # the stale one is left alone
    # a stale vehicle drifting at a drone at rest: braking cannot help; it is reported
    f = filt()
    vel = np.array([[0.0, 0, 0], [-5.0, 0, 0]])
    f.filter(pos, vel, np.zeros((2, 3)), 0.05, fresh=stale)
    assert f.last is not None and f.last.unresolved_pairs == 1


def test_loss_run_ticks_is_the_p999_run_of_lost_packets() -> None:
    assert [loss_run_ticks(x) for x in (0.0, 0.001, 0.05, 0.1, 0.2, 0.5)] == [0, 0, 2, 2, 4, 9]
    for loss in (0.01, 0.03, 0.2, 0.37, 0.8):
        m = loss_run_ticks(loss)  # a run longer than m follows a packet with p <= 1e-3
        assert loss ** (m + 1) <= 1e-3 < loss**m


def test_a_state_predicted_by_its_age_is_the_state_now() -> None:
    """States handed over 0 to 9 ticks late (and between ticks): the filter's prediction by age
    is the plant's state now, to rounding, and the pack keeps rho_min on those old states."""
    rng = np.random.default_rng(7)
    n, dt, lag, lat = 6, 0.05, 0.5, 0.1
    pos = np.stack([np.cos(np.arange(n)), np.sin(np.arange(n)), np.zeros(n)], 1) * 5.0
    filt = BarrierFilter(barrier_params(keep_m=1.0, max_accel_m_s2=A_MAX, lag_s=lag,
                                        latency_s=lat), n)
    fine = 5  # the plant at dt / 5, so states exist between the loop's ticks
    plant = LaggedDoubleIntegratorBackend(pos, dt_s=dt / fine, response=VehicleResponse(lag, 0.0))
    hist: list[tuple[np.ndarray, np.ndarray]] = []
    pend = [np.zeros((n, 3))] * (round(lat / dt) + 1)  # the latency, in loop ticks
    low, worst = math.inf, 0.0
    for k in range(160):
        for _ in range(fine):
            hist.append(plant.states())
            plant.send(Setpoints(pend[0], np.zeros((n, 3))))
        p_now, v_now = plant.states()
        late = rng.integers(0, min(len(hist), 9 * fine + 1), size=n)  # 0..0.45 s
        p = np.stack([hist[-late[i]][0][i] if late[i] else p_now[i] for i in range(n)])
        v = np.stack([hist[-late[i]][1][i] if late[i] else v_now[i] for i in range(n)])
        age = late * dt / fine
        if k > 10:
            pp, vv, known = filt._predict_by_age(p, v, age)
            assert known.all()
            worst = max(worst, float(np.abs(pp - p_now).max()), float(np.abs(vv - v_now).max()))
        to = -p_now + rng.normal(0.0, 0.5, size=(n, 3))  # all to the centre at full acceleration
        u = A_MAX * to / np.linalg.norm(to, axis=1, keepdims=True)
        v_n = np.linalg.norm(v_now, axis=1, keepdims=True)
        u = np.where(v_n > V_MAX, -A_MAX * v_now / np.maximum(v_n, 1e-12), u)
        pend = [*pend[1:], filt.filter(p, v, u, dt, age_s=age)]
        i, j = np.triu_indices(n, 1)
        low = min(low, float(np.linalg.norm(p_now[i] - p_now[j], axis=1).min()))
    assert worst < 1e-9
    assert low >= 1.0 and filt.braking_drone_ticks > 0 and filt.unresolved_pair_ticks == 0
    # older than max_age_s (or than the history kept, as in the first ticks): a stale obstacle
    before = filt.aged_out_drone_ticks
    filt.filter(p, v, u, dt, age_s=np.full(n, 0.6))
    assert filt.aged_out_drone_ticks == before + n
    assert filt.last is not None and not (filt.last.braking.any() or filt.last.turned.any())


def test_a_period_that_changes_every_tick_keeps_the_model() -> None:
    """A real-time loop hands the filter each tick's own step, never twice the same (fly: the
    show time since the last tick). The filter keeps the commands in flight and the ghost's
    history across the change, so the ages stay known and head-on drones brake (it used to
    start from nothing at every new period: every age unknown, every drone a stale obstacle,
    nothing filtered)."""
    rng = np.random.default_rng(3)
    pos = np.array([[-12.0, 0.0, 0.0], [12.0, 0.0, 0.0], [0.0, -12.0, 0.5], [0.0, 12.0, 0.5]])
    vel = -np.sign(pos) * np.array([6.0, 6.0, 0.0])
    n = len(pos)
    filt = BarrierFilter(barrier_params(keep_m=1.0, max_accel_m_s2=A_MAX, lag_s=0.5,
                                        latency_s=0.1), n)
    out = np.zeros((n, 3))
    for k in range(60):
        dt = 0.05 * (1.0 + rng.uniform(-0.05, 0.05))
        out = filt.filter(pos, vel, np.zeros((n, 3)), dt, age_s=np.full(n, 0.02))
        assert len(filt._hist) == min(k + 1, filt._hist.maxlen or 0)  # kept across the changes
        assert filt._sent[-1] is out
        pos, vel = pos + vel * dt + 0.5 * out * dt * dt, vel + out * dt
    assert filt.aged_out_drone_ticks == n  # the first tick only: no history yet
    assert filt.braking_drone_ticks > 0


def _swap_on_a_lossy_link(loss: float, ages: bool, dt: float = 0.05) -> tuple[float, Any]:
    show = load_show(SHOWS / "antipodal_12_barrier.yaml")
    resp = VehicleResponse(0.55, 0.1, loss=loss, seed=0)
    ctrl = controller_from_show(show, dt_s=dt, response=resp)
    plant = make_plant(np.asarray(show.initial_enu_m, float), dt_s=dt, response=resp, lossy=True)
    assert isinstance(plant, LaggedDoubleIntegratorBackend)
    lossy: LaggedDoubleIntegratorBackend = plant  # (the narrowing, for the class below)
    assert ctrl.safety_filter is not None
    filt = ctrl.safety_filter

    class Link:
        def states(self) -> tuple[np.ndarray, np.ndarray]:
            if ages:
                filt.age_s = lossy.age_s
            return plant.states()

        def send(self, sp: Setpoints) -> None:
            plant.send(sp)
            q = lossy.true_states()[0]
            d = np.linalg.norm(q[:, None] - q[None], axis=2)
            low[0] = min(low[0], float(d[np.triu_indices(len(q), 1)].min()))

    low = [math.inf]
    closed_loop(ctrl, Link(), t0_s=0.0, dt_s=dt, steps=round(float(show.duration_s) / dt))
    return low[0], plant


def test_the_swap_keeps_rho_min_with_20_percent_loss_when_ages_are_known() -> None:
    """The antipodal swap at 8 m/s and 4 m/s^2 on the lossy lagged plant (20 % of the
    observations and of the commands lost): the filter, told each state's age, keeps rho_min."""
    low, plant = _swap_on_a_lossy_link(0.2, ages=True)
    assert plant.observations_lost > 0 and plant.commands_lost > 0
    assert low >= 1.0, low


def test_the_lossy_plant_is_seeded_and_its_truth_is_apart_from_what_it_reports() -> None:
    resp = VehicleResponse(0.5, 0.1, loss=0.3, seed=4)
    p0 = np.zeros((5, 3))
    runs = []
    for _ in range(2):
        plant = LaggedDoubleIntegratorBackend(p0, dt_s=0.05, response=resp, lossy=True)
        ages: list[np.ndarray] = []
        for k in range(40):
            plant.send(Setpoints(np.full((5, 3), 1.0 if k < 20 else -1.0), np.zeros((5, 3))))
            ages.append(plant.age_s.copy())
        runs.append((plant.states()[0].copy(), plant.true_states()[0].copy(), np.array(ages)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])  # seeded
    obs, truth, age_rows = runs[0]
    assert age_rows.max() > 0 and not np.array_equal(obs, truth)
    stale = age_rows[-1] > 0
    assert np.array_equal(obs[~stale], truth[~stale])
    # the loss counts only when asked for: the same response without `lossy` is a perfect link
    plain = make_plant(p0, dt_s=0.05, response=resp)
    assert isinstance(plain, LaggedDoubleIntegratorBackend)
    plain.send(Setpoints(np.ones((5, 3)), np.zeros((5, 3))))
    assert plain.states()[0] is plain.true_states()[0]


def test_thresholds_name_rho_min_and_min_distance() -> None:
    show = load_show(SHOWS / "paper_triangle.yaml")
    th = safety_thresholds(show)
    assert th == SafetyThresholds(1.0, show.safety.min_distance_m, "apf", None)
    assert "controller.avoidance.rho_min" in th.rho_min_label()
    assert "safety.min_distance_m" in th.min_distance_label()
    t3 = SafetyThresholds(1.0, 3.0)
    assert [t3.classify(x) for x in (0.5, 2.0, 3.5)] == ["collision", "below_min_distance", "ok"]
    raw = copy.deepcopy(show.raw)
    raw["controller"]["avoidance"] |= {"method": "barrier", "keep_m": 3.0}
    tb = safety_thresholds(load_show_dict(raw))
    assert tb.method == "barrier" and tb.guaranteed_m == 3.0
    raw["controller"]["avoidance"]["keep_m"] = 0.5
    with pytest.raises(ShowFileError, match="keep_m"):
        load_show_dict(raw)


def test_schema_defaults_are_the_filters() -> None:
    m = AvoidanceModel()
    assert (m.method, m.lag_s, m.latency_s) == ("apf", DEFAULT_LAG_S, DEFAULT_LATENCY_S)
    ctrl = controller_from_show(load_show(SHOWS / "paper_triangle.yaml"))
    assert ctrl.params.barrier is None and ctrl.safety_filter is None


def _dist(x: float | None) -> float:
    assert x is not None
    return x


def _apf(show_name: str) -> Show:
    raw = copy.deepcopy(load_show(SHOWS / show_name).raw)
    raw["controller"]["avoidance"]["method"] = "apf"
    return load_show_dict(raw, path=show_name)


def test_antipodal_12_at_8_m_s_barrier_keeps_rho_min_apf_does_not() -> None:
    show = load_show(SHOWS / "antipodal_12_barrier.yaml")
    rep = closed_loop_checks(show)  # preflight's simulated closed loop (20 Hz, lagged vehicles)
    assert not [f for f in rep.findings if f.check in ("sim_collision", "sim_min_distance")]
    assert rep.figures["sim"]["min_distance_m"] >= 1.0
    assert rep.figures["sim"]["thresholds"].guaranteed_m == 1.0
    res = simulate(show)  # 50 Hz
    assert _dist(res.metrics.min_inter_drone_distance_m) >= 1.0
    assert res.params["barrier_unresolved_pair_ticks"] == 0
    assert res.params["barrier_braking_drone_ticks"] > 0
    apf = closed_loop_checks(_apf("antipodal_12_barrier.yaml"))
    col = [f for f in apf.findings if f.check == "sim_collision"]
    assert col and apf.figures["sim"]["min_distance_m"] == pytest.approx(0.903, abs=0.01)
    assert "controller.avoidance.rho_min" in col[0].message and col[0].limit == 1.0


def test_crossing_100_barrier_keeps_rho_min() -> None:
    show = load_show(SHOWS / "crossing_100_barrier.yaml")
    res = simulate(show, dt_s=0.05)
    assert _dist(res.metrics.min_inter_drone_distance_m) >= 1.0
    assert res.metrics.collisions == 0
    assert res.params["barrier_unresolved_pair_ticks"] == 0
    apf = simulate(_apf("crossing_100_barrier.yaml"), dt_s=0.05)
    assert _dist(apf.metrics.min_inter_drone_distance_m) < 1.0  # the crossing needs the barrier


def test_apf_reproduces_the_paper_exactly() -> None:
    show = load_show(SHOWS / "paper_triangle.yaml")
    m = simulate(show).metrics
    assert round(_dist(m.final_formation_error_m), 6) == 0.000126
    assert round(_dist(m.min_inter_drone_distance_m), 3) == 5.0
    assert round(_dist(m.time_to_formation_s), 2) == 6.68
    assert round(_dist(m.mean_control_effort), 3) == 0.064
    raw = copy.deepcopy(show.raw)
    raw["controller"]["avoidance"]["method"] = "apf"
    r1, r2 = simulate(show), simulate(load_show_dict(raw))
    np.testing.assert_array_equal(r1.pos_enu_m, r2.pos_enu_m)
    assert set(r1.params) == {"k1", "k2", "k3", "b", "rho_min", "d", "delta"}


def test_keep_m_holds_safety_min_distance() -> None:
    raw = copy.deepcopy(load_show(SHOWS / "antipodal_12_barrier.yaml").raw)
    raw["controller"]["avoidance"]["keep_m"] = 3.0
    raw["safety"]["min_distance_m"] = 3.0
    show = load_show_dict(raw)
    assert safety_thresholds(show).guaranteed_m == 3.0
    res = simulate(show, dt_s=0.05)
    assert _dist(res.metrics.min_inter_drone_distance_m) >= 3.0
    assert res.params["barrier_unresolved_pair_ticks"] == 0
