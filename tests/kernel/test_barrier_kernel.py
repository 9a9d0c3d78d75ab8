"""The compiled barrier filter (``showctl.control.safety.CompiledBarrierFilter``, its decision in
``showctl.kernel.barrier``) against the numpy filter (``showctl.control.safety.BarrierFilter``):
the same commands, choices and statistics to 1e-9, tick by tick
on the same inputs (lockstep), on the swap, the crossing, a paper show and random packs."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from showctl.control.adapter import controller_from_show, response_for_show
from showctl.control.safety import BarrierFilter, BarrierParams
from showctl.show import Show, load_show, load_show_dict
from showctl.sim import LaggedDoubleIntegratorBackend, Setpoints, VehicleResponse, make_plant

pytest.importorskip("numba")

from showctl.control.safety import CompiledBarrierFilter  # noqa: E402
from showctl.kernel.barrier import box_pairs  # noqa: E402

SHOWS = Path(__file__).resolve().parents[2] / "shows"
TOL = 1e-9
A_MAX = 4.0
V_MAX = 8.0


class Lockstep(BarrierFilter):
    """The numpy filter, with the compiled one fed the same inputs at every tick (each with
    its own state) and every output compared. Counts the ticks and the drone-ticks of each
    choice."""

    def __init__(self, params: BarrierParams, n: int) -> None:
        super().__init__(params, n)
        self.comp = CompiledBarrierFilter(params, n)
        self.ticks_seen = 0
        self.braked = 0
        self.turned = 0
        self.worst = 0.0

    def filter(self, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, dt_s: float,
               fresh: np.ndarray | None = None, age_s: np.ndarray | None = None
               ) -> np.ndarray:
        a = super().filter(pos, vel, acc, dt_s, fresh=fresh, age_s=age_s)
        b = self.comp.filter(pos, vel, acc, dt_s, fresh=fresh, age_s=age_s)
        ra, rb = self.last, self.comp.last
        assert ra is not None and rb is not None
        self.worst = max(self.worst, float(np.abs(a - b).max(initial=0.0)))
        assert self.worst <= TOL, f"tick {self.ticks_seen}: commands differ by {self.worst}"
        assert np.array_equal(ra.braking, rb.braking), f"tick {self.ticks_seen}: brake"
        assert np.array_equal(ra.turned, rb.turned), f"tick {self.ticks_seen}: turn"
        assert ra.pairs_checked == rb.pairs_checked
        assert ra.unresolved_pairs == rb.unresolved_pairs
        assert (ra.min_predicted_m == rb.min_predicted_m
                or abs(ra.min_predicted_m - rb.min_predicted_m) <= TOL)
        for name in ("braking_drone_ticks", "unresolved_pair_ticks", "initial_unsafe_pairs",
                     "aged_out_drone_ticks", "ticks"):
            assert getattr(self, name) == getattr(self.comp, name), name
        assert np.abs(self._acc - self.comp._acc).max(initial=0.0) <= TOL
        self.ticks_seen += 1
        self.braked += int(ra.braking.sum())
        self.turned += int(ra.turned.sum())
        return a

    def reset(self) -> None:
        super().reset()
        if hasattr(self, "comp"):
            self.comp.reset()


def lockstep_show(show: Show, duration_s: float | None = None, dt_s: float = 0.05) -> Lockstep:
    """The show's closed loop (the law, the filter, the lagged vehicles it assumes) with both
    filters in lockstep; the reference's commands fly."""
    resp = response_for_show(show)
    ctrl = controller_from_show(show, dt_s=dt_s, response=resp)
    assert ctrl.safety_filter is not None
    lock = ctrl.safety_filter = Lockstep(ctrl.safety_filter.params, ctrl.safety_filter.n)
    plant = make_plant(np.asarray(show.initial_enu_m, dtype=float), dt_s=dt_s, response=resp)
    steps = int(round(float(show.duration_s if duration_s is None else duration_s) / dt_s))
    for k in range(steps):
        pos, vel = plant.states()
        plant.send(ctrl.step(k * dt_s, pos, vel, dt_s, None))
    return lock


def test_antipodal_swap_12_agrees_and_brakes_and_turns() -> None:
    """The 12-drone antipodal swap at 8 m/s, 4 m/s^2 (the show of tests/control): every tick."""
    lock = lockstep_show(load_show(SHOWS / "antipodal_12_barrier.yaml"))
    assert lock.ticks_seen > 100
    assert lock.braked > 0 and lock.turned > 0  # both replacements of the nominal happen


@pytest.mark.timeout(300)
def test_crossing_100_agrees() -> None:
    lock = lockstep_show(load_show(SHOWS / "crossing_100_barrier.yaml"), duration_s=16.0)
    assert lock.braked > 0 and lock.turned > 0


def test_paper_triangle_with_barrier_agrees() -> None:
    raw = copy.deepcopy(load_show(SHOWS / "paper_triangle.yaml").raw)
    raw["controller"]["avoidance"] |= {"method": "barrier", "lag_s": 0.5, "latency_s": 0.1}
    lock = lockstep_show(load_show_dict(raw, path="paper_triangle (barrier)"), duration_s=10.0)
    assert lock.ticks_seen == 200


def test_a_domain_too_sparse_for_cells_takes_the_kd_tree_and_agrees() -> None:
    """Drones kilometres apart in three dimensions with one close, closing pair: the cell grid
    would be too sparse, the reference's KD-tree gives the pairs."""
    pos = np.array([[0.0, 0.0, 0.0], [12.0, 0.0, 0.0], [4000.0, 0.0, 0.0],
                    [0.0, 5000.0, 3000.0], [-3000.0, 2000.0, -4000.0]])
    vel = np.array([[4.0, 0.0, 0.0], [-4.0, 0.0, 0.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    _, _, ok = box_pairs(pos, pos + 1.0, np.ones(5, dtype=bool), 1.5)
    assert not ok  # the cell grid refuses this domain
    lock = _pack(pos, vel, lag=0.5, lat=0.1, dt=0.05, steps=20, seed=1, chase=False)
    assert lock.braked > 0


def _pack(pos: np.ndarray, vel: np.ndarray, *, lag: float, lat: float, dt: float, steps: int,
          seed: int, stale_p: float = 0.0, age_max: float = 0.0, nan_p: float = 0.0,
          chase: bool = True, loss: float = 0.0) -> Lockstep:
    """Drones chasing one another at full acceleration (the worst nominal; ``chase=False``:
    no command) through both filters on the lagged plant; some states stale, aged or not
    finite at random."""
    rng = np.random.default_rng(seed)
    n = pos.shape[0]
    params = BarrierParams(1.0, A_MAX, response=VehicleResponse(lag, lat, loss=loss))
    lock = Lockstep(params, n)  # with loss: a longer hold and the loss margin
    plant = LaggedDoubleIntegratorBackend(pos, vel, dt_s=dt, response=VehicleResponse(lag, lat))
    target = (np.arange(n) + 1) % n
    for k in range(steps):
        p, v = plant.states()
        if k % 10 == 0:
            target = np.asarray((target + rng.integers(1, max(2, n), size=n)) % n)
            target = np.where(target == np.arange(n), (target + 1) % n, target)
        to = p[target] - p + rng.normal(0.0, 0.3, size=p.shape)
        u = A_MAX * to / np.maximum(np.linalg.norm(to, axis=1, keepdims=True), 1e-12)
        if not chase:  # keep the velocity they have
            u = np.zeros_like(p)
        vn = np.linalg.norm(v, axis=1, keepdims=True)
        u = np.where(vn > V_MAX, -A_MAX * v / np.maximum(vn, 1e-12), u)
        fresh: np.ndarray = np.asarray(rng.random(n) >= stale_p)
        age: np.ndarray | None = (np.asarray(rng.uniform(0.0, age_max, size=n))
                                  if age_max > 0 else None)
        pm = p.copy()
        pm[rng.random(n) < nan_p] = np.nan
        a = lock.filter(pm, v, u, dt, fresh=fresh, age_s=age)
        plant.send(Setpoints(np.nan_to_num(a), v + np.nan_to_num(a) * dt))
    return lock


def test_a_pack_of_eight_brakes_and_turns() -> None:
    rng = np.random.default_rng(3)
    pos = np.stack([np.cos(np.arange(8)), np.sin(np.arange(8)), np.zeros(8)], 1) * 6.0
    pos += rng.normal(0.0, 0.2, size=pos.shape)
    lock = _pack(pos, np.zeros((8, 3)), lag=0.5, lat=0.1, dt=0.05, steps=160, seed=3)
    assert lock.braked > 0 and lock.turned > 0


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(2, 40),
    lag=st.sampled_from([0.0, 0.2, 0.5]),
    lat=st.floats(0.0, 0.15),
    dt=st.sampled_from([0.02, 0.05]),
    speed=st.floats(0.0, V_MAX),
    spread=st.sampled_from([2.0, 6.0, 15.0]),
    stale_p=st.sampled_from([0.0, 0.0, 0.1]),
    age_max=st.sampled_from([0.0, 0.0, 0.3, 0.8]),
    nan_p=st.sampled_from([0.0, 0.0, 0.05]),
    loss=st.sampled_from([0.0, 0.0, 0.2]),
)
def test_random_packs_agree(seed: int, n: int, lag: float, lat: float, dt: float, speed: float,
                            spread: float, stale_p: float, age_max: float, nan_p: float,
                            loss: float) -> None:
    """Random packs (some starting inside keep_m, some states stale, old or not finite, some
    filters allowing for 20 % loss): the two filters agree at every tick."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-spread, spread, size=(n, 3)) * np.array([1.0, 1.0, 0.3])
    d = rng.normal(size=(n, 3))
    vel = speed * d / np.linalg.norm(d, axis=1, keepdims=True)
    _pack(pos, vel, lag=lag, lat=lat, dt=dt, steps=int(round(1.5 / dt)), seed=seed,
          stale_p=stale_p, age_max=age_max, nan_p=nan_p, loss=loss)


def test_simulate_uses_the_compiled_filter_with_numba(monkeypatch: pytest.MonkeyPatch) -> None:
    from showctl.sim import simulate

    show = load_show(SHOWS / "antipodal_12_barrier.yaml")
    seen: list[Any] = []
    orig = CompiledBarrierFilter.filter

    def spy(self: CompiledBarrierFilter, *a: Any, **kw: Any) -> np.ndarray:
        seen.append(1)
        return orig(self, *a, **kw)

    monkeypatch.setattr(CompiledBarrierFilter, "filter", spy)
    a = simulate(show, duration_s=1.0, kernel="numba")
    n_numba = len(seen)
    b = simulate(show, duration_s=1.0, kernel="numpy")
    assert n_numba == 50 and len(seen) == 50  # numba: every tick; numpy: none
    assert np.abs(a.accel_enu_m_s2 - b.accel_enu_m_s2).max() <= TOL
    for key in ("barrier_braking_drone_ticks", "barrier_unresolved_pair_ticks",
                "barrier_initial_unsafe_pairs", "barrier_min_predicted_m"):
        assert a.params[key] == b.params[key], key


def test_preflight_closed_loop_and_fly_use_the_compiled_filter(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Preflight's closed loop (fly's gate: the fleet's response with 20 % loss allowed for, the
    ideal plant of full-state setpoints) flies the compiled filter with numba and gives the
    numpy run's figures exactly; fly's filter on the measured states is the compiled one too."""
    from showctl.control.safety import barrier_params
    from showctl.flight.commanded import CommandedState
    from showctl.preflight.closed_loop import fly_simulated

    show = load_show(SHOWS / "antipodal_12_barrier.yaml")
    seen: list[int] = []
    orig = CompiledBarrierFilter.filter

    def spy(self: CompiledBarrierFilter, *a: Any, **kw: Any) -> np.ndarray:
        seen.append(1)
        return orig(self, *a, **kw)

    monkeypatch.setattr(CompiledBarrierFilter, "filter", spy)
    resp = VehicleResponse(0.55, 0.155, loss=0.2)
    figures = []
    for kernel in ("numba", "numpy"):
        monkeypatch.setenv("SHOWCTL_KERNEL", kernel)
        st = fly_simulated(show, response=resp, plant=VehicleResponse(0.0, 0.0), duration_s=8.0)
        figures.append((st.min_distance_m, st.min_distance_pair, st.max_accel_m_s2))
        if kernel == "numba":
            assert len(seen) == 160  # every tick
    assert len(seen) == 160  # numpy: none
    assert figures[0] == figures[1]
    limits = controller_from_show(show).params.limits
    params = barrier_params(keep_m=1.0, max_accel_m_s2=A_MAX)
    monkeypatch.setenv("SHOWCTL_KERNEL", "numba")
    assert type(CommandedState(3, limits, barrier=params).filter) is CompiledBarrierFilter
    monkeypatch.setenv("SHOWCTL_KERNEL", "numpy")
    assert type(CommandedState(3, limits, barrier=params).filter) is BarrierFilter
