"""shows/hi_40.yaml through fly's pre-arm gate and flown on the emulator (issue 11's last blocker).

The gate simulates the show phase from where fly starts the show clock (the start positions at
show height) through the setpoint mode flown (full-state: the law's loop on the commanded state),
with each emulator flavour's limits (its parameter defaults, read as fly reads them) and the
autopilot's response. One 40-drone flight (about three minutes of wall time) is shared by the
end-to-end assertions.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from flyharness import fly_sitl, min_true_distance

from showctl.flight import events as ev
from showctl.flight.gate import LIMIT_PARAMETERS, FleetLimits, gate_checks
from showctl.flight.sequence import FlyConfig
from showctl.link.autopilots import ardupilot, px4
from showctl.link.messages import FULL_STATE
from showctl.preflight import closed_loop_checks, static_checks
from showctl.preflight.closed_loop import fly_simulated
from showctl.preflight.live import link_loss_checks
from showctl.show import load_show
from showctl.sim.plant import VehicleResponse
from sitl.params import ARDUPILOT_PARAMS, PX4_PARAMS

ROOT = Path(__file__).resolve().parents[2]
HI40 = ROOT / "shows" / "hi_40.yaml"
LATENCY_S = 0.11
"""The link latency the gate measured on the emulator (parameter round trip + one loop period:
0.07-0.11 s on a loaded machine); the largest seen."""


def _emulator_limits(flavor: str) -> FleetLimits:
    """The limits fly reads from an emulated fleet: the flavour's parameter defaults through
    :data:`LIMIT_PARAMETERS` (lowest of each field)."""
    table = PX4_PARAMS if flavor == "px4" else ARDUPILOT_PARAMS
    low: dict[str, float] = {}
    for name, fld, scale in LIMIT_PARAMETERS[flavor]:
        if name in table:
            low[fld] = min(low.get(fld, math.inf), table[name][0] * scale)
    return FleetLimits(**low, per_vehicle={}, missing=())


def _response(flavor: str) -> VehicleResponse:
    lag = (px4.PX4 if flavor == "px4" else ardupilot.ArduCopter).response_lag_s
    return VehicleResponse(lag_s=lag, latency_s=LATENCY_S)


# ---- the takeoff is not the show's vertical speed ------------------------------------------
def _climb_show(tmp_path: Path) -> Path:
    """Four drones standing on the ground whose first formation is 20 m up: the takeoff climb
    from z = 0 to 20 m at t = 0 is far faster than ``safety.allowed_vertical_speed_m_s``, the show
    after it a slow 2 m sideways move."""
    raw = {
        "version": 1, "name": "climb then slide", "drones": 4,
        "initial": [[0, 0, 0], [5, 0, 0], [0, 5, 0], [5, 5, 0]],
        "formations": [
            {"t": 0, "offsets": [[0, 0, 20], [5, 0, 20], [0, 5, 20], [5, 5, 20]], "hold_s": 2},
            {"t": 12, "offsets": [[2, 0, 20], [7, 0, 20], [2, 5, 20], [7, 5, 20]], "hold_s": 4},
        ],
        "duration_s": 16,
    }
    path = tmp_path / "climb.yaml"
    path.write_text(yaml.safe_dump(raw))
    return path


@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
@pytest.mark.parametrize("setpoint", [FULL_STATE, None])
def test_gate_does_not_count_the_takeoff_climb(tmp_path, flavor, setpoint):
    show = load_show(_climb_show(tmp_path))
    vmax = show.safety.allowed_vertical_speed_m_s
    # the premise: simulated from the ground, the climb to the first formation is too fast
    ground = fly_simulated(show, start_enu_m=show.initial_enu_m)
    assert ground.max_vertical_speed_m_s > 2.0 * vmax
    g = gate_checks(show, limits=_emulator_limits(flavor), response=_response(flavor),
                    setpoint=setpoint)
    assert g.passed, [f.message for f in g.blocking]
    sim = g.figures["sim"]
    assert sim["max_vertical_speed_m_s"] < 0.05  # the show part is level
    assert "start positions at show height" in sim["phase"]
    # preflight's own closed loop simulates the same phase and says so
    pre = closed_loop_checks(show)
    assert pre.passed and pre.figures["sim"]["phase"] == sim["phase"]
    assert static_checks(show).passed  # the takeoff itself is the plan check's (it is fine)


# ---- hi_40 through the gate, both emulator flavours -----------------------------------------
@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_hi40_passes_the_gate_with_each_emulator_flavour(flavor):
    show = load_show(HI40)
    g = gate_checks(show, limits=_emulator_limits(flavor), response=_response(flavor),
                    setpoint=FULL_STATE)
    assert g.passed, [f.message for f in g.blocking]
    sim = g.figures["sim"]
    th = show.safety
    # measured: closest approach 3.543 m (drones at t = 42.6 s), 0.89 m/s horizontal, 1.50 m/s
    # vertical (the show's limits.max_vertical_speed_m_s, the fleets' descent limit)
    assert sim["min_distance_m"] == pytest.approx(3.543, abs=0.01)
    assert sim["min_distance_m"] >= th.min_distance_m + 0.45  # the pass margin kept
    assert sim["max_vertical_speed_m_s"] <= 1.5 + 1e-3
    assert sim["max_horizontal_speed_m_s"] == pytest.approx(0.89, abs=0.02)
    assert sim["collisions"] == 0
    assert sim["plant"].ideal and g.figures["response"].lag_s == _response(flavor).lag_s
    # the fleet's limits were applied: its descent limit is the show's own
    assert g.show.limits.max_vertical_speed_m_s == 1.5


def test_hi40_passes_preflight_on_the_default_thresholds():
    """Every check of ``showctl preflight``, the link-loss forecast of both firmwares included
    (nothing ignored)."""
    show = load_show(HI40)
    assert show.safety.min_distance_m == 3.0 and show.safety.allowed_vertical_speed_m_s == 2.0
    rep = static_checks(show)
    rep.extend(closed_loop_checks(show))
    ll, reports = link_loss_checks(show)
    rep.extend(ll)
    assert rep.passed, [f.message for f in rep.findings]
    # a loss of the ground station at its worst moment keeps every pair above rho_min (1 m);
    # measured: PX4 2.49 m (one set), ArduCopter 1.81 m (per-formation heights; one set 1.74 m);
    # below safety.min_distance_m, and the verdict says so
    for ap, r in reports.items():
        assert r.forecast.min_distance_m > show.controller.avoidance.rho_min, ap
        assert r.verdict in ("ok", "below_min_distance"), ap


def test_hi40_through_the_lag_is_refused_for_velocity_modes():
    """Flown with velocity / acceleration setpoints the law acts through PX4's 0.55 s lag: the
    designed gains do not tolerate it on this graph (the commanded acceleration saturates, the
    vertical speed overshoots the fleet's 1.5 m/s); the gate still says so for those modes."""
    g = gate_checks(load_show(HI40), limits=_emulator_limits("px4"), response=_response("px4"),
                    setpoint="velocity+accel")
    assert not g.passed and "sim_speed" in {f.check for f in g.blocking}
    assert g.figures["sim"]["max_accel_m_s2"] == pytest.approx(4.0, abs=1e-6)  # saturated


# ---- hi_40 flown on the emulator (one flight, several assertions) ---------------------------
@pytest.fixture(scope="module")
def hi40_flight():
    return fly_sitl(HI40, flavor="px4", config=FlyConfig())  # every check, nothing ignored


@pytest.mark.timeout(600)
def test_hi40_flies_to_completion(hi40_flight):
    run = hi40_flight
    assert run.error is None, f"{run.error!r}\n" + "\n".join(e.text() for e in run.events[-20:])
    assert run.report["outcome"] == "completed", run.report["reasons"]
    assert run.of(ev.GateChecked) and run.of(ev.ShowStarted)
    assert run.report["ignored_checks"] == []  # the link-loss forecast passed too
    ll = run.report["link_loss"]
    assert ll["set"] and all(v["ok"] for v in ll["vehicles"])
    assert ll["forecast"]["min_distance_m"] > 1.0 and ll["windows"]  # the heights set, recorded
    assert not np.any(run.final["armed"]) and np.all(run.final["landed"])


@pytest.mark.timeout(600)
def test_hi40_truth_keeps_the_min_distance(hi40_flight):
    run = hi40_flight
    show = load_show(HI40)
    closest = min_true_distance(run.truth)
    print(f"hi_40 flown (px4, full-state): true closest pass {closest:.3f} m")  # shown with -s
    assert closest >= show.safety.min_distance_m, closest
    assert run.report["collisions"] == 0


@pytest.mark.timeout(600)
def test_hi40_report_says_what_the_gate_simulated(hi40_flight, tmp_path):
    pre = hi40_flight.report["preflight"]
    assert "start positions at show height" in pre["sim"]["phase"]
    assert pre["sim"]["plant"]["lag_s"] == 0.0 and pre["response"]["lag_s"] == pytest.approx(0.55)
    assert pre["sim"]["min_distance_m"] >= 3.0
    out = tmp_path / "report.json"
    out.write_text(json.dumps(hi40_flight.report))  # the --json document is JSON as it stands
    assert json.loads(out.read_text())["outcome"] == hi40_flight.report["outcome"]
