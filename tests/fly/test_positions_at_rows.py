"""Fly's pair figures compare drones at the same instant: each logged sample carried by its age."""

from __future__ import annotations

import numpy as np

from showctl.flight.report import FlyLog, LogRow, positions_at_rows, track_figures


def _row(t: float, pos: np.ndarray, vel: np.ndarray, age: np.ndarray) -> LogRow:
    n = len(pos)
    z = np.zeros((n, 3))
    return LogRow(t, z, z, pos, vel, pos.copy(), age, np.zeros(n, dtype=np.int64),
                  np.full((n, 3), np.nan))


def test_a_late_sample_is_carried_to_the_rows_instant() -> None:
    # two drones 1.5 m apart closing at 2 m/s each; drone 2's sample is 0.2 s older than drone 1's
    # (lost packets): raw, the pair reads 1.5 m; at the row's instant it is 0.9 m, below rho_min
    log = FlyLog(2)
    pos = np.array([[0.0, 0.0, 10.0], [1.5, 0.0, 10.0]])
    vel = np.array([[2.0, 0.0, 0.0], [-2.0, 0.0, 0.0]])
    log.append(_row(1.0, pos, vel, np.array([0.05, 0.25])))
    now = positions_at_rows(log, stale_s=0.5)
    np.testing.assert_allclose(now[0, 0], [0.1, 0.0, 10.0])
    np.testing.assert_allclose(now[0, 1], [1.0, 0.0, 10.0])
    fig = track_figures(log, stale_s=0.5, rho_min_m=1.0, anchored=True,
                        finished=np.ones(2, bool), dt_s=0.05)
    assert fig.min_inter_drone_distance_m is not None
    assert abs(fig.min_inter_drone_distance_m - 0.9) < 1e-12
    assert fig.collisions == 1  # the pair below rho_min is counted at the same instant


def test_a_stale_row_already_predicted_is_carried_only_up_to_the_stale_limit() -> None:
    log = FlyLog(1)
    log.append(_row(2.0, np.array([[0.0, 0.0, 5.0]]), np.array([[0.0, 1.0, 0.0]]),
                    np.array([1.2])))
    now = positions_at_rows(log, stale_s=0.5)
    np.testing.assert_allclose(now[0, 0], [0.0, 0.5, 5.0])  # the backend did the rest
