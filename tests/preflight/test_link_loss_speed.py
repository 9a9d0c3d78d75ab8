"""The link-loss forecast without every pair at every step, and fly polling while it runs.

The forecast's closest pair (``_pair_minimum``: a KD-tree over blocks of steps, only the pairs
its motion bound leaves measured) against the all-pairs computation it replaced: the same
minimum to 1e-9, the same pair and step, on random packs with ties and on whole forecasts
(showcase_25 simulated as fly flies it, a random crossing); and fly's pre-arm computations run
in a worker while the fleet keeps being polled.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import numpy as np
import pytest

import showctl.flight.failsafe as fs
from showctl.errors import AbortedError
from showctl.flight.sequence import Flight
from showctl.show.load import load_show

ROOT = Path(__file__).resolve().parents[2]


def test_pair_minimum_is_the_all_pairs_minimum_on_random_packs() -> None:
    rng = np.random.default_rng(7)
    for trial in range(200):
        s_n, n = int(rng.integers(1, 70)), int(rng.integers(2, 40))
        q = np.cumsum(rng.normal(0.0, 0.4, (s_n, n, 3)), axis=0) + rng.uniform(0, 12, (1, n, 3))
        if trial % 4 == 0:  # whole metres: many equal distances, the tie order must agree
            q = np.round(q)
        if trial % 7 == 0:  # standing still for a while (the landed tail of a forecast)
            q[s_n // 2:] = q[s_n // 2]
        got, want = fs._pair_minimum(q), fs._pair_minimum_all(q)
        assert abs(got[0] - want[0]) <= 1e-9, (trial, got, want)
        assert got[1:] == want[1:], (trial, got, want)
    q = np.zeros((3, 4, 3))
    q[:, :, 0] = np.arange(4.0)
    q[1, 2] = np.nan  # a non-finite state: measured pair by pair
    assert fs._pair_minimum(q) == fs._pair_minimum_all(q)


def _same(a: fs.LinkLossForecast, b: fs.LinkLossForecast) -> None:
    assert np.allclose(a.per_loss[:, 0], b.per_loss[:, 0], rtol=0.0, atol=0.0)
    assert np.max(np.abs(a.per_loss[:, 1] - b.per_loss[:, 1])) <= 1e-9
    assert abs(a.min_distance_m - b.min_distance_m) <= 1e-9
    assert (a.loss_t_s, a.drones, a.at_t_s) == (b.loss_t_s, b.drones, b.at_t_s)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("action", ["rtl", "land"])
def test_forecast_is_unchanged_on_showcase_25(monkeypatch: pytest.MonkeyPatch,
                                              action: str) -> None:
    show = load_show(ROOT / "shows" / "showcase_25.yaml")
    fl = fs.simulated_flight(show)
    pol = fs.LinkLossPolicy(action=cast(fs.LinkLossAction, action))
    fast = fs.link_loss_forecast(show, autopilot="px4", policy=pol, every_s=2.0, flight=fl)
    monkeypatch.setattr(fs, "_pair_minimum", fs._pair_minimum_all)
    slow = fs.link_loss_forecast(show, autopilot="px4", policy=pol, every_s=2.0, flight=fl)
    _same(fast, slow)


@pytest.mark.timeout(300)
def test_forecast_is_unchanged_on_a_random_crossing(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    n, t_n, dt = 30, 120, 0.1
    a = rng.uniform(-20, 20, (n, 3)) + [0, 0, 25]
    b = rng.uniform(-20, 20, (n, 3)) + [0, 0, 25]
    u = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, t_n))[:, None, None]
    pos = a[None] + u * (b - a)[None]
    vel = np.asarray(np.gradient(pos, dt, axis=0), dtype=np.float64)
    t = np.arange(t_n, dtype=np.float64) * dt
    home = a.copy()
    home[:, 2] = 0.0
    for flavor, action in (("ardupilot", "rtl"), ("px4", "land")):
        kw: dict[str, Any] = dict(
                  policy=fs.LinkLossPolicy(action=cast(fs.LinkLossAction, action)),
                  autopilot=flavor, ground_z_m=np.zeros(n), home_m=home, a_max_m_s2=4.0,
                  every_s=1.0, keep_m=2.0)
        fast = fs.forecast_link_loss(t, pos, vel, **kw)
        with monkeypatch.context() as m:
            m.setattr(fs, "_pair_minimum", fs._pair_minimum_all)
            slow = fs.forecast_link_loss(t, pos, vel, rtl=fast.rtl, **kw)
        _same(fast, slow)


class _Fleet:
    """Counts polls (a real fleet reads telemetry and sends HEARTBEATs in each)."""

    def __init__(self) -> None:
        self.polls: list[float] = []
        self.threads: set[str] = set()

    def poll(self, timeout_s: float = 0.0) -> int:
        self.polls.append(time.monotonic())
        self.threads.add(threading.current_thread().name)
        time.sleep(timeout_s)
        return 0


def test_fly_keeps_polling_the_fleet_while_it_computes() -> None:
    fleet = _Fleet()
    abort = SimpleNamespace(level=0)
    me = cast(Flight, SimpleNamespace(fleet=fleet, abort=abort))  # what it uses of a Flight

    def work() -> float:
        time.sleep(0.5)  # a long simulation (numpy lets the polling thread run)
        return 42.0

    t0 = time.monotonic()
    assert Flight._while_polling(me, work) == 42.0
    gaps = np.diff([t0, *fleet.polls])
    assert len(fleet.polls) >= 10 and float(np.max(gaps)) < 0.25, gaps
    assert fleet.threads == {threading.current_thread().name}

    def fails() -> float:
        raise ValueError("bad show")

    with pytest.raises(ValueError, match="bad show"):
        Flight._while_polling(me, fails)
    abort.level = 1
    with pytest.raises(AbortedError):
        Flight._while_polling(me, work)
