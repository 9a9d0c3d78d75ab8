"""The range preflight states around a link-loss forecast: the firmware's estimate error
(:data:`showctl.preflight.live.ESTIMATE_ERROR`) as 3 sigma of two vehicles' relative error."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from showctl.preflight.live import ESTIMATE_ERROR, EstimateError, link_loss_report
from showctl.show import load_show

ROOT = Path(__file__).resolve().parents[2]


def test_walk_through_the_position_loop_is_the_filtered_gauss_markov_variance():
    # de/dt = -kp e + b, b Gauss-Markov (std s, tau): var e = s^2 tau / (kp (1 + kp tau))
    e = EstimateError(vel_std_m_s=0.3, vel_tau_s=2.0, pos_std_m=0.0, kp_per_s=1.0)
    assert e.std_m == pytest.approx(0.3 * math.sqrt(2.0 / 3.0))
    # a slow walk (tau >> 1/kp) is held to s / kp; a fast one averages out
    slow = EstimateError(0.3, 1e4, 0.0, 1.0)
    assert slow.std_m == pytest.approx(0.3, rel=1e-3)
    assert EstimateError(0.3, 1e-4, 0.0, 1.0).std_m < 0.01
    # the position estimate's error adds in quadrature; two vehicles: sqrt 2, 3 sigma
    both = EstimateError(0.3, 2.0, 0.2, 1.0)
    assert both.std_m == pytest.approx(math.hypot(e.std_m, 0.2))
    assert both.spread_m() == pytest.approx(3 * math.sqrt(2) * both.std_m)


def test_px4_forecast_states_its_range_and_ardupilot_none():
    show = load_show(ROOT / "shows" / "paper_triangle.yaml")
    px4 = link_loss_report(show, autopilot="px4")
    ap = link_loss_report(show, autopilot="ardupilot")
    assert px4.spread_m == pytest.approx(ESTIMATE_ERROR["px4"].spread_m())
    assert 1.0 < px4.spread_m < 1.5  # 3 sigma of the recorded SIH flight's estimate error
    fig = px4.figures()
    assert fig["min_distance_low_m"] == pytest.approx(px4.forecast.min_distance_m - px4.spread_m)
    assert ap.spread_m == 0.0 and ap.figures()["min_distance_low_m"] == ap.forecast.min_distance_m
