"""Each unsafe show of the corpus trips exactly its intended check, right drones and time."""

from __future__ import annotations

from pathlib import Path

import pytest

from showctl.preflight import closed_loop_checks, static_checks
from showctl.show import load_show

DATA = Path(__file__).parent / "data"

# file: (check, drones, times (any of), value, tolerance on time and value)
EXPECTED: dict[str, tuple[str, tuple[int, ...], tuple[float | None, ...], float | None, float]] = {
    "min_distance_keyframe.yaml": ("min_distance", (1, 2), (20.0,), 2.0, 1e-3),
    "close_pass_between_samples.yaml": ("min_distance", (1, 2), (15.125,), 0.3, 1e-3),
    "horizontal_speed.yaml": ("horizontal_speed", (1,), (15.0,), 11.25, 1e-3),
    "vertical_speed.yaml": ("vertical_speed", (4,), (15.0,), 3.75, 1e-3),
    "acceleration.yaml": ("acceleration", (3,), (5.4226, 6.5774), 3 * 10 / 3**0.5 / 4, 1e-3),
    "altitude.yaml": ("altitude", (3,), (0.0,), 160.0, 1e-6),
    "ground.yaml": ("ground", (2,), (25.0,), -3.0, 1e-3),
    "min_nav_altitude.yaml": ("min_nav_altitude", (1,), (15.0,), 1.0, 1e-3),
    "geofence_polygon.yaml": ("geofence", (1,), (25.0,), -10.0, 1e-3),
    "geofence_ceiling.yaml": ("geofence", (1, 2, 3, 4), (0.0,), 19.0, 1e-6),
    "battery.yaml": ("battery", (), (None,), 1010.0, 1e-6),
    "continuity.yaml": ("continuity", (1, 2, 3, 4), (10.0,), 1.0, 1e-6),
    "avoidance.yaml": ("avoidance", (), (None,), 0.4, 1e-9),
    "avoidance_room.yaml": ("avoidance_room", (1, 2), (0.0,), 4.0, 1e-6),
    "takeoff.yaml": ("takeoff", (1, 2), (0.0,), 2.0, 1e-6),
    "takeoff_low.yaml": ("takeoff", (2,), (0.0,), 2.0, 1e-6),
    "landing.yaml": ("landing", (1, 2), (30.0,), 2.0, 1e-6),
    "gains.yaml": ("gains", (), (None,), None, 0.0),
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_unsafe_show_trips_exactly_its_check(name: str) -> None:
    check, drones, times, value, tol = EXPECTED[name]
    report = static_checks(load_show(DATA / name))
    assert not report.passed
    assert {f.check for f in report.findings} == {check}, report.findings
    assert len(report.findings) == 1, report.findings
    f = report.findings[0]
    assert f.drones == drones
    if times == (None,):
        assert f.t_s is None
    else:
        assert f.t_s is not None and min(abs(f.t_s - t) for t in times) <= max(tol, 2e-3)
    if value is not None:
        assert f.value == pytest.approx(value, abs=max(tol, 1e-3))
    assert f.limit is not None or check in ("gains",)
    assert f.message


@pytest.mark.timeout(60)
def test_closing_speed_show() -> None:
    report = static_checks(load_show(DATA / "closing_speed.yaml"))
    assert [f.check for f in report.findings] == ["closing_speed"]
    f = report.findings[0]
    assert f.drones == (1, 2)
    assert f.t_s is not None and 14.0 <= f.t_s <= 16.0  # near the pass at t = 15
    assert f.limit == pytest.approx((4 * 4.0 * (3.0 - 1.0)) ** 0.5)  # sqrt(4 a (d - rho_min))
    assert f.value is not None and f.value > f.limit


@pytest.mark.timeout(60)
def test_gains_finding_names_the_slow_decay() -> None:
    f = static_checks(load_show(DATA / "gains.yaml")).findings[0]
    assert f.value is not None and f.limit is not None and f.value < f.limit
    assert "decays" in f.message


@pytest.mark.timeout(60)
def test_every_corpus_file_is_covered() -> None:
    files = {p.name for p in DATA.glob("*.yaml")}
    # vertical_swap.yaml: the link-loss forecast's show (tests/preflight/test_link_loss_windows.py)
    assert files == set(EXPECTED) | {"closing_speed.yaml", "sim_collision.yaml",
                                     "vertical_swap.yaml"}


@pytest.mark.timeout(60)
def test_sim_collision_only_in_the_closed_loop() -> None:
    show = load_show(DATA / "sim_collision.yaml")
    assert static_checks(show).passed  # the reference is safe
    rep = closed_loop_checks(show)
    assert {f.check for f in rep.findings} == {"sim_collision", "sim_min_distance"}
    for f in rep.findings:
        assert f.drones == (1, 2)
        assert f.t_s is not None and 0.0 < f.t_s < 20.0
    col = next(f for f in rep.findings if f.check == "sim_collision")
    assert col.value is not None and col.value < 1.0  # closer than rho_min = 1 m
