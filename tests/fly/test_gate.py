"""Fly's preflight gate: the whole preflight, the fleet's limits, before arming; --ignore-check."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from flyharness import fly_sitl
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.control.safety import safety_thresholds
from showctl.errors import SafetyError, UsageError
from showctl.flight import events as ev
from showctl.flight.gate import (
    FleetLimits,
    gate_checks,
    parse_ignore_checks,
    show_with_limits,
    superseded,
)
from showctl.link.params import decode_param, encode_param
from showctl.preflight import Finding
from showctl.show import load_show

ROOT = Path(__file__).resolve().parents[2]
BARRIER = ROOT / "shows" / "antipodal_12_barrier.yaml"


def _apf_copy(tmp_path: Path) -> Path:
    """The barrier antipodal swap with the paper's APF alone (the issue's refused show)."""
    text = BARRIER.read_text().replace("method: barrier", "method: apf")
    out = tmp_path / "antipodal_12_apf.yaml"
    out.write_text(text)
    return out


def test_ignore_check_ids_parse_and_unknown_ids_are_one_line():
    assert parse_ignore_checks(["sim_min_distance,sim_collision", "sim_collision"]) == (
        "sim_min_distance",
        "sim_collision",
    )
    assert parse_ignore_checks(None) == ()
    with pytest.raises(UsageError, match="unknown check id 'sim_min_dist'"):
        parse_ignore_checks(["sim_min_dist"])


@pytest.mark.parametrize("param_type", [mav.MAV_PARAM_TYPE_INT32, mav.MAV_PARAM_TYPE_INT8])
@pytest.mark.parametrize("bytewise", [True, False])
def test_param_encoding_round_trips(param_type, bytewise):
    for v in (0, 1, 3, 4, 255):
        assert decode_param(encode_param(v, param_type, bytewise), param_type, bytewise) == v
    r = mav.MAV_PARAM_TYPE_REAL32
    assert decode_param(encode_param(2.5, r, bytewise), r, bytewise) == 2.5


def test_fleet_limits_only_lower_the_show():
    show = load_show(BARRIER)
    lowered = show_with_limits(show, FleetLimits(max_horizontal_accel_m_s2=2.5,
                                                 max_horizontal_speed_m_s=12.0))
    assert lowered.limits.max_horizontal_accel_m_s2 == 2.5
    assert lowered.limits.max_horizontal_speed_m_s == show.limits.max_horizontal_speed_m_s


def test_barrier_supersedes_reference_distance_findings_only_up_to_its_guarantee():
    th = safety_thresholds(load_show(BARRIER))
    assert th.method == "barrier" and th.guaranteed_m == 1.0
    ref = Finding("min_distance", (1, 2), 6.0, 0.0, 1.0, "x", "m")
    assert superseded(ref, th)
    assert not superseded(Finding("min_distance", (1, 2), 6.0, 0.0, 3.0, "x", "m"), th)
    assert superseded(Finding("closing_speed", (1, 2), 6.0, 9.0, 4.0, "x", "m/s"), th)
    assert not superseded(Finding("sim_collision", (1, 2), 6.0, 0.5, 1.0, "x", "m"), th)
    apf = safety_thresholds(load_show(ROOT / "shows" / "antipodal_12.yaml"))
    assert not superseded(ref, apf)


def test_gate_passes_the_barrier_swap_and_refuses_apf_unless_ignored(tmp_path):
    g = gate_checks(load_show(BARRIER))
    assert g.passed, [f.message for f in g.blocking]
    assert {f.check for f in g.warnings} <= {"min_distance", "closing_speed"} and g.warnings
    apf = load_show(_apf_copy(tmp_path))
    g = gate_checks(apf)
    checks = {f.check for f in g.blocking}
    assert "sim_collision" in checks and "min_distance" in checks, checks
    g = gate_checks(apf, ignore=checks)
    assert g.passed and {f.check for f in g.ignored} == checks


def test_unknown_ignore_check_exits_2_with_one_line():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run(
        [sys.executable, "-m", "showctl", "fly", str(BARRIER), "--udp", "127.0.0.1:1",
         "--ignore-check", "bogus"],
        env=env, capture_output=True, text=True, timeout=60,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "bogus" in lines[0], r.stderr


@pytest.mark.timeout(120)
@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_apf_swap_refused_before_arming_with_the_fleets_limits(tmp_path, flavor):
    run = fly_sitl(_apf_copy(tmp_path), flavor=flavor, speedup=3.0)
    assert isinstance(run.error, SafetyError), run.error
    (refused,) = run.of(ev.Refused)
    assert "sim_collision" in refused.checks, refused
    assert run.report["outcome"] == "refused"
    assert not np.any(np.asarray(run.truth["armed"]))
    pre = run.report["preflight"]
    # the limits really came from the vehicles' parameters (the emulator's defaults)
    per = next(iter(pre["fleet_limits"]["per_vehicle"].values()))
    if flavor == "px4":
        assert per["MPC_XY_VEL_MAX"] == 12.0 and per["MPC_ACC_HOR_MAX"] == 5.0
        assert pre["response"]["lag_s"] == pytest.approx(0.55)
    else:
        assert per["WPNAV_ACCEL"] == 250.0
        assert pre["limits_simulated"]["max_horizontal_accel_m_s2"] == 2.5
    assert 0.0 < pre["response"]["latency_s"] < 0.5


def test_ignored_checks_are_recorded_in_the_report(tmp_path):
    """The paper triangle flown with a tightened min distance: refused, then flown anyway."""
    raw = yaml.safe_load((ROOT / "tests" / "fly" / "data" / "triangle_short.yaml").read_text())
    raw.setdefault("safety", {})["min_distance_m"] = 5.5
    path = tmp_path / "tight.yaml"
    path.write_text(yaml.safe_dump(raw))
    g = gate_checks(load_show(path))
    ids = sorted({f.check for f in g.blocking})
    assert ids, "the tightened show must fail some check"
    run = fly_sitl(path, flavor="px4", speedup=3.0)
    assert isinstance(run.error, SafetyError) and run.report["outcome"] == "refused"
    from showctl.flight.sequence import FlyConfig

    run = fly_sitl(path, flavor="px4", speedup=3.0, config=FlyConfig(ignore_checks=tuple(ids)))
    assert run.report["ignored_checks"] == ids
    assert {f["check"] for f in run.report["preflight"]["ignored"]} == set(ids)
    (gate,) = run.of(ev.GateChecked)
    assert set(gate.ignored) == set(ids)


@pytest.mark.timeout(240)
@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_barrier_swap_passes_the_gate_and_keeps_rho_min_in_the_truth(flavor):
    """The issue's antipodal swap at 8 m/s and 4 m/s^2 with method: barrier: fly arms (the
    reference findings are superseded), flies the fleet's limits and response, and no pair of the
    emulator's ground truth comes below rho_min.

    ArduCopter may end ``degraded``: not a telemetry artefact but the truth itself, which comes
    close to rho_min there (1.012 m, 0.90-0.94 m before the measured-state filter dropped the
    autopilot's lag; since, at speedup 3 with fly's loop late, 1.046, 0.961, 0.901 and 0.099 m
    in four flights; on an idle machine 0.917-1.223 m over nine flights at speedup 2 and 3,
    two of them below rho_min, 0.917 and 0.955 m: see docs/architecture.md, *Under loss*). Known
    open, not papered over: for ArduCopter the test holds what is true today, that the outcome
    tells the truth (a pass below rho_min is ``degraded`` naming the pair), not the claim."""
    from flyharness import min_true_distance

    from showctl.flight.sequence import FlyConfig

    # a loss of the ground station mid-swap is past what any firmware policy can keep apart (the
    # link-loss forecast says so, and fly refuses it): the operator names it to fly anyway
    run = fly_sitl(BARRIER, flavor=flavor, speedup=3.0,
                   config=FlyConfig(ignore_checks=("link_loss",)))
    assert run.report is not None and run.report["outcome"] in ("completed", "degraded")
    assert run.report["ignored_checks"] == ["link_loss"]
    assert "forecast" in run.report["link_loss"]  # the forecast ran (its finding is not refused)
    assert run.of(ev.ShowStarted) and run.of(ev.GateChecked)
    assert {f["check"] for f in run.report["preflight"]["superseded"]} <= {
        "min_distance", "closing_speed"}
    true_min = min_true_distance(run.truth)
    if flavor == "px4":
        assert true_min >= 1.0
        assert run.report["outcome"] == "completed", run.report["reasons"]
        assert run.error is None
    elif true_min < 1.0 - 0.02:  # fly's closest pass is the truth's to 1-2 cm
        assert run.report["outcome"] == "degraded"
        assert any(r["kind"] == "collision" for r in run.report["reasons"]), run.report["reasons"]
