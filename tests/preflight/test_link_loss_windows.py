"""Per-formation (windowed) return heights: designed per window, forecast through every switch
for each mix of old and new heights, and switched in flight without blocking the show loop.

``tests/preflight/data/vertical_swap.yaml``: two drones stacked in one column swap their vertical
order between formations (B over A over B's spot, side by side, then A over B over A's spot). One
set of heights cannot serve both stacks; one set per formation can.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import showctl.flight.failsafe as fs
from showctl.control.safety import safety_thresholds
from showctl.show.limits import effective_limits
from showctl.show.load import load_show

ROOT = Path(__file__).resolve().parents[2]
SWAP = ROOT / "tests" / "preflight" / "data" / "vertical_swap.yaml"


def test_pair_minimum_with_twins_is_the_all_pairs_minimum() -> None:
    """Two versions of each vehicle (old and new height): every pair under all four mixes, never
    a vehicle against itself."""
    rng = np.random.default_rng(11)
    for trial in range(150):
        s_n, n = int(rng.integers(1, 40)), int(rng.integers(2, 16))
        q = np.cumsum(rng.normal(0.0, 0.4, (s_n, n, 3)), axis=0) + rng.uniform(0, 12, (1, n, 3))
        q2 = q + rng.normal(0.0, 0.3, q.shape) * (trial % 3)  # trial % 3 == 0: twins coincide
        if trial % 4 == 0:
            q, q2 = np.round(q), np.round(q2)
        both = np.concatenate([q, q2], axis=1)
        got, want = fs._pair_minimum(both, n), fs._pair_minimum_all(both, n)
        assert abs(got[0] - want[0]) <= 1e-9, (trial, got, want)
        assert got[1:] == want[1:], (trial, got, want)
        assert got[3] - got[2] != n
    assert fs._pair_minimum(np.zeros((3, 2, 3)), 1)[0] == np.inf  # one vehicle: no pair


@pytest.fixture(scope="module")
def swap() -> dict[str, object]:
    show = load_show(SWAP)
    fl = fs.simulated_flight(show)
    th = safety_thresholds(show)
    kw = dict(policy=fs.policy_of(show), autopilot="px4", ground_z_m=fl.home_m[:, 2],
              home_m=fl.home_m, a_max_m_s2=float(effective_limits(show).max_horizontal_accel_m_s2))
    return {"show": show, "fl": fl, "th": th, "kw": kw}


def _forecast(swap: dict[str, object], plan: fs.RtlPlan) -> fs.LinkLossForecast:
    fl = swap["fl"]
    assert isinstance(fl, fs.SimulatedFlight)
    kw = swap["kw"]
    assert isinstance(kw, dict)
    return fs.forecast_link_loss(fl.t_s, fl.pos_m, fl.vel_m_s, every_s=1.0, dt_s=0.05, rtl=plan,
                                 **kw)


def test_one_set_of_heights_cannot_serve_a_vertical_swap(swap: dict[str, object]) -> None:
    fl = swap["fl"]
    assert isinstance(fl, fs.SimulatedFlight)
    kw = swap["kw"]
    assert isinstance(kw, dict)
    static = fs.design_rtl(fl.t_s, fl.pos_m, fl.vel_m_s, keep_m=3.0, ceiling_m=150.0, **kw)
    fc = _forecast(swap, static)
    assert fc.min_distance_m < 1.0  # below rho_min: one drone climbs through the other


def test_per_formation_heights_keep_the_swap_apart(swap: dict[str, object]) -> None:
    show = swap["show"]
    fc = fs.link_loss_forecast(show, autopilot="px4", every_s=1.0)
    plan = fc.rtl
    assert plan is not None and len(plan.windows) == len(show.keyframes)  # type: ignore[attr-defined]
    assert [w.start_s for w in plan.windows] == [0.0] + fs.window_starts_of(show)
    # drone 1 (A) under drone 2 (B) returns lower while B is over it, higher once it is over B
    stacked_b_over_a = plan.windows[plan.window_at(14.0)].altitudes_m
    stacked_a_over_b = plan.windows[plan.window_at(36.0)].altitudes_m
    assert stacked_b_over_a[0] < stacked_b_over_a[1]
    assert stacked_a_over_b[0] > stacked_a_over_b[1]
    # the worst loss keeps the show's own distances (its closest pass, in the takeoff move)
    assert fc.min_distance_m >= swap["th"].min_distance_m  # type: ignore[attr-defined]
    # PX4's loiter height over home is each drone's highest return height: no descent before
    # the wait, whichever window's height it returned at
    assert np.allclose(plan.descend_m, np.max([w.altitudes_m for w in plan.windows], axis=0))
    p = fs.plan_parameters("px4", fs.policy_of(show), plan, 0)
    assert p["RTL_RETURN_ALT"] == plan.altitudes_m[0] and p["RTL_DESCEND_ALT"] == plan.descend_m[0]
    assert fs.switched_parameters("ardupilot", 21.0) == {"RTL_ALT": 2100.0}


def test_the_forecast_checks_every_mix_of_old_and_new_heights(swap: dict[str, object]) -> None:
    """A switch at the moment the drones stand stacked (A over B): while it runs B may already
    hold its new low height and A still its old low one, or A its new high one and B its old high
    one. With the switch taking no time the forecast sees no problem; allowed 4 s, it finds the
    mix in which one climbs through the other."""
    show = swap["show"]
    b_high, a_high = np.array([15.0, 21.0]), np.array([21.0, 15.0])
    t_stack = float(show.keyframes[3].t_s)  # type: ignore[attr-defined]
    wins = (fs.RtlWindow(0.0, b_high), fs.RtlWindow(t_stack, a_high))
    instant = _forecast(swap, fs.RtlPlan(b_high, 10.0, wins, 0.0))
    mixed = _forecast(swap, fs.RtlPlan(b_high, 10.0, wins, 4.0))
    assert instant.at(t_stack + 1.0) >= 3.0
    assert mixed.at(t_stack + 1.0) < 1.0  # caught: both climb to 21 m (or both to 15 m)
    assert t_stack <= mixed.loss_t_s < t_stack + 4.0
    assert mixed.at(t_stack + 5.0) == pytest.approx(instant.at(t_stack + 5.0))  # switch over
    new, old = mixed.rtl.heights_at(t_stack + 1.0)  # type: ignore[union-attr]
    assert old is not None and np.array_equal(new, a_high) and np.array_equal(old, b_high)


class _Vehicles:
    """Echoes PARAM_SETs like an autopilot, dropping the first ``drop`` sends of each vehicle."""

    def __init__(self, drop: dict[tuple[int, int], int]) -> None:
        self.drop = dict(drop)
        self.held: dict[tuple[tuple[int, int], str], tuple[float, float]] = {}
        self.sent: list[tuple[tuple[int, int], str, float]] = []
        self.now = 0.0

    def echo(self, key: tuple[int, int], name: str) -> tuple[float, float] | None:
        return self.held.get((key, name))

    def send(self, key: tuple[int, int], name: str, value: float) -> bool:
        self.sent.append((key, name, value))
        if self.drop.get(key, 0) > 0:
            self.drop[key] -= 1
            return True
        self.held[(key, name)] = (value, self.now)
        return True


def test_the_switcher_sends_changed_heights_at_each_window_and_confirms_them() -> None:
    wins = (fs.RtlWindow(0.0, np.array([15.0, 18.0, 21.0])),
            fs.RtlWindow(10.0, np.array([15.0, 21.0, 18.0])),
            fs.RtlWindow(20.0, np.array([18.0, 21.0, 18.0])))
    plan = fs.RtlPlan(wins[0].altitudes_m, 10.0, wins, 4.0)
    keys = [(0, 1), (0, 2), (0, 3)]
    veh = _Vehicles({(0, 3): 3})  # drone 3's first three PARAM_SETs are lost
    sw = fs.RtlSwitcher(plan, keys, ["px4", "px4", "ardupilot"], ["d1", "d2", "d3"],
                        veh.echo, veh.send)
    done = []
    t = 0.0
    while t < 30.0:
        veh.now = t
        rec = sw.tick(t, t)
        if rec is not None:
            done.append(rec)
        if t == pytest.approx(13.0, abs=1e-9):
            assert sw.late(t) == []  # within the 4 s allowed
        t = round(t + 0.05, 2)
    assert not sw.active
    first, second = sw.records
    # window 1: drones 2 and 3 change (one parameter each), drone 1 keeps its height
    assert first.wanted == {"d2": {"RTL_RETURN_ALT": 21.0}, "d3": {"RTL_ALT": 1800.0}}
    assert first.sent_s == pytest.approx(10.0) and first.confirmed["d2"] == pytest.approx(10.0)
    # drone 3 answered the fourth send, re-sent every SWITCH_RESEND_S
    assert first.sends == 5
    tick = 0.05  # a re-send goes out at the first tick SWITCH_RESEND_S after the last one
    assert (10.0 + 3 * fs.SWITCH_RESEND_S - 1e-9 <= first.confirmed["d3"]
            <= 10.0 + 3 * (fs.SWITCH_RESEND_S + tick) + 1e-9)
    assert first.took_s is not None and first.took_s < plan.switch_s
    assert second.wanted == {"d1": {"RTL_RETURN_ALT": 18.0}} and second.done_s is not None
    assert [r.window for r in done] == [1, 2]
    assert second.as_dict()["late"] == []
    # a vehicle that never answers is named once the switch outlasts what the forecast allowed
    veh2 = _Vehicles({(0, 2): 10**6})
    sw2 = fs.RtlSwitcher(plan, keys, ["px4"] * 3, ["d1", "d2", "d3"], veh2.echo, veh2.send)
    for t in np.arange(0.0, 15.0, 0.05):
        veh2.now = float(t)
        sw2.tick(float(t), float(t))
    assert sw2.late(14.9) == ["d2"] and sw2.records[0].as_dict()["late"] == ["d2"]
    assert sw2.active  # still re-sending
