"""The fly log's named columns and the report's documented keys, from a synthetic flight."""

from __future__ import annotations

import json

import numpy as np
import pytest

from showctl.flight import events as ev
from showctl.flight.report import (
    LOG_COLUMNS,
    FlyLog,
    FlyReport,
    LogRow,
    LoopFigures,
    VehicleRow,
    track_figures,
)
from showctl.sim.metrics import compute_metrics


def _log(n: int = 3, steps: int = 5) -> FlyLog:
    log = FlyLog(n)
    for k in range(steps):
        pos = np.array([[0.0, 0.0, 5.0], [3.0, 0.0, 5.0], [6.0, 0.0, 5.0]])
        pos[2, 0] -= 0.5 * k  # drone 3 closes on drone 2: 1.0 m at the last tick
        age = np.full(n, 0.05)
        if k == 1:
            age[1] = 2.0  # stale: not judged at this tick
            pos[1] = pos[0]  # (a predicted position on top of drone 1)
        log.append(
            LogRow(
                t_s=0.05 * k,
                cmd_vel_m_s=np.zeros((n, 3)),
                cmd_acc_m_s2=np.zeros((n, 3)),
                pos_m=pos,
                vel_m_s=np.zeros((n, 3)),
                ref_m=np.array([[0.0, 0.0, 5.0], [3.0, 0.0, 5.0], [6.0, 0.0, 5.0]]),
                position_age_s=age,
                phase=np.full(n, 5),
                rgb=np.full((n, 3), np.nan),
            )
        )
    return log


def test_columns_by_name_and_written_files(tmp_path):
    log = _log()
    assert log.data.shape == (5, 3, len(LOG_COLUMNS))
    assert log.column("drone")[0].tolist() == [1.0, 2.0, 3.0]
    assert log.columns("pos_e_m", "pos_n_m", "pos_u_m")[-1, 2].tolist() == [4.0, 0.0, 5.0]
    log.write(tmp_path)
    npz = np.load(tmp_path / "fly_log.npz")
    assert tuple(npz["columns"]) == LOG_COLUMNS and npz["data"].shape == (5, 3, 25)
    head = (tmp_path / "fly_log.csv").read_text().splitlines()[0]
    assert head.split(",") == list(LOG_COLUMNS)


def test_track_figures_judge_fresh_drones_only():
    fig = track_figures(
        _log(), stale_s=0.5, rho_min_m=1.2, anchored=True, finished=np.ones(3, bool), dt_s=0.05
    )
    assert fig.min_inter_drone_distance_m == pytest.approx(1.0)  # not the stale 0 m
    assert fig.collisions == 1 and fig.steps == 5
    assert fig.per_vehicle_max_error_m[2] == pytest.approx(2.0)


def test_report_keys_and_merge_of_the_safety_figures(tmp_path):
    log = _log()
    finished = np.array([True, True, False])  # drone 3 did not finish
    track = track_figures(
        log, stale_s=0.5, rho_min_m=1.2, anchored=True, finished=finished, dt_s=0.05
    )
    pos = log.columns("pos_e_m", "pos_n_m", "pos_u_m")
    ref = log.columns("ref_e_m", "ref_n_m", "ref_u_m")
    fresh = [0, 2, 3, 4]  # the finishers' ticks without the stale prediction
    m = compute_metrics(
        log.column("t_s")[fresh, 0], pos[fresh, :2], ref[fresh, :2], rho_min_m=1.2
    )
    rep = FlyReport(
        "completed",
        "synthetic",
        3,
        events=[ev.ShowStarted(0.2, 20.0), ev.AllDisarmed(())],
        vehicles=[VehicleRow(i + 1, 0, i + 1, "px4", "down") for i in range(3)],
        loop=LoopFigures.of([0.05, 0.05, 0.06], [0.01, 0.02]),
        track=track,
        metrics=m,
        metrics_drones=[1, 2],
    )
    d = rep.as_dict()
    for key in (
        "outcome", "show", "drones", "vehicles", "loop_period_p50_ms", "loop_period_p99_ms",
        "loop_period_max_ms", "loop_work_p50_ms", "loop_work_p99_ms", "max_position_age_s",
        "rate_hz", "anchored", "messages_received", "messages_lost", "messages_sent", "events",
        "per_vehicle_max_error_m", "final_formation_error_m", "min_inter_drone_distance_m",
        "collisions", "steps", "dt_s", "metrics_drones", "time_to_formation_s",
    ):
        assert key in d, key
    # the finishers' metrics (drones 1 and 2: 3 m apart) never hide drone 3's close pass
    assert d["min_inter_drone_distance_m"] == pytest.approx(1.0) and d["collisions"] == 1
    assert d["events"][0] == {
        "type": "show_started", "duration_s": 0.2, "rate_hz": 20.0,
        "message": "show started: 0.2 s at 20 Hz",
    }
    rep.write_json(tmp_path / "r.json")
    back = json.loads((tmp_path / "r.json").read_text())
    assert back["vehicles"][0] == {
        "drone": 1, "network": 0, "sysid": 1, "autopilot": "px4", "phase": "down"
    }


def test_refused_report_has_only_the_refusal():
    rep = FlyReport("refused", "s", 3, events=[ev.Refused(("slot",), "no")], refused=True)
    d = rep.as_dict()
    assert set(d) == {"outcome", "show", "drones", "events", "reasons", "ignored_checks"}
    assert d["events"][0]["checks"] == ("slot",)
