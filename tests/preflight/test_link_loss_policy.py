"""The link-loss policy: its firmware parameters, the layered return's design, the forecast and
the preflight check (``link_loss``) on the shipped shows."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import pytest

from showctl.flight.failsafe import (
    FailsafeCheck,
    LinkLossPolicy,
    RtlPlan,
    apply_failsafe,
    design_rtl,
    firmware_parameters,
    forecast_link_loss,
    policy_of,
)
from showctl.preflight.live import (
    failsafe_findings,
    failsafe_wanted,
    link_loss_checks,
    link_loss_report,
)
from showctl.show import load_show

if TYPE_CHECKING:
    from showctl.link.params import FleetParams

ROOT = Path(__file__).resolve().parents[2]
TRIANGLE = ROOT / "shows" / "paper_triangle.yaml"
SHOWCASE = ROOT / "shows" / "showcase_25.yaml"


def test_policy_parameters_per_firmware():
    land = LinkLossPolicy("land", timeout_s=1.0)
    assert firmware_parameters("px4", land) == {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 4.0}
    ap = firmware_parameters("ardupilot", land)
    assert ap["FS_GCS_ENABLE"] == 5.0 and ap["GUID_TIMEOUT"] == 1.0
    assert ap["FS_GCS_TIMEOUT"] == 3.0  # three 1 Hz HEARTBEATs: one may be lost in a reconnect
    rtl = LinkLossPolicy("rtl")
    assert firmware_parameters("px4", rtl, 18.0, 12.0) == {
        "COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 3.0, "RTL_RETURN_ALT": 18.0,
        "RTL_DESCEND_ALT": 18.0, "RTL_LAND_DELAY": 12.0, "RTL_CONE_ANG": 0.0}
    ap = firmware_parameters("ardupilot", rtl, 18.0, 12.0)
    assert ap["FS_GCS_ENABLE"] == 1.0 and ap["RTL_ALT"] == 1800.0
    assert ap["RTL_LOIT_TIME"] == 12000.0 and ap["RTL_CONE_SLOPE"] == 0.0
    assert ap["RTL_CLIMB_MIN"] == 0.0 and ap["RTL_ALT_FINAL"] == 0.0
    assert firmware_parameters("unknown", rtl) == {}


def test_default_policy_is_the_layered_return_unless_the_file_names_one(tmp_path):
    assert policy_of(load_show(TRIANGLE)).action == "rtl"  # the file names none
    text = SHOWCASE.read_text().replace("safety:\n", "safety:\n  link_loss: {action: land}\n")
    named = tmp_path / "land.yaml"
    named.write_text(text)
    assert policy_of(load_show(named)).action == "land"


def test_failsafe_check_names_what_disagrees():
    c = FailsafeCheck("sysid 3", {"COM_OBL_RC_ACT": 4.0, "COM_OF_LOSS_T": 1.0},
                      {"COM_OBL_RC_ACT": 0.0, "COM_OF_LOSS_T": None})
    assert not c.ok
    assert c.problem() == ("sysid 3: COM_OBL_RC_ACT reads 0 (wanted 4), COM_OF_LOSS_T did not "
                           "answer (wanted 1)")
    (f,) = failsafe_findings([c, FailsafeCheck("sysid 1", {"X": 1.0}, {"X": 1.0})], [3, 1])
    assert f.check == "failsafe" and f.drones == (3,) and "COM_OBL_RC_ACT reads 0" in f.message


STACK_KW: dict[str, Any] = dict(autopilot="px4", ground_z_m=np.zeros(3), a_max_m_s2=4.0)


def _stack() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Three drones in one column 3.5 m apart, at rest; homes 6 m apart on a line."""
    pos = np.array([[[0.0, 0.0, 5.0], [0.0, 0.3, 8.5], [0.3, 0.0, 12.0]]] * 3)
    t = np.array([0.0, 0.5, 1.0])
    home = np.array([[-6.0, 0.0, 0.0], [0.0, 0.0, 0.0], [6.0, 0.0, 0.0]])
    return t, pos, np.zeros_like(pos), home


def test_layered_return_keeps_stacked_drones_apart_where_landing_does_not():
    t, pos, vel, home = _stack()
    land = forecast_link_loss(t, pos, vel, policy=LinkLossPolicy("land"), home_m=home,
                              **STACK_KW)
    assert land.min_distance_m < 0.5  # the column lands onto itself
    rtl = forecast_link_loss(t, pos, vel, policy=LinkLossPolicy("rtl", rtl_base_m=6.0,
                                                                rtl_step_m=1.0),
                             home_m=home, keep_m=3.0, ceiling_m=60.0, **STACK_KW)
    assert rtl.rtl is not None
    alt = rtl.rtl.altitudes_m
    # ordered as stacked (no climb crosses another drone), each above its own highest point
    assert alt[0] < alt[1] < alt[2] and np.all(alt >= pos[0, :, 2] + 1.0 - 1e-9)
    assert rtl.min_distance_m == pytest.approx(3.5, abs=0.05)  # the column's own gap
    assert rtl.rtl.land_delay_s >= 5.0  # the arrivals' spread plus the margin


def test_the_layers_stay_under_the_ceiling():
    t, pos, vel, home = _stack()
    pol = LinkLossPolicy("rtl", rtl_base_m=6.0, rtl_step_m=1.0)
    plan = design_rtl(t, pos, vel, policy=pol, home_m=home, keep_m=3.0, ceiling_m=12.5,
                      **STACK_KW)
    assert plan.altitudes_m.max() <= 12.5  # the top drone (12 m) returns where it is


def test_the_operator_is_told_when_no_policy_keeps_the_show_safe():
    from showctl.control.safety import SafetyThresholds
    from showctl.flight.failsafe import LinkLossForecast
    from showctl.preflight.live import LinkLossReport

    fc = LinkLossForecast("rtl", 30.0, 1.2, (2, 3), 41.0, np.array([[30.0, 1.2]]))
    r = LinkLossReport("rtl", "px4", fc, {"rtl": 1.2, "land": 0.4}, SafetyThresholds(1.5, 3.0))
    assert r.verdict == "collision" and not r.any_safe
    assert "no policy the firmware offers keeps this show safe: land 0.4 m, rtl 1.2 m" in (
        r.message())
    f = r.finding()
    assert f is not None and (f.value, f.limit, f.drones) == (1.2, 1.5, (2, 3))


@pytest.fixture(scope="module")
def showcase_checks():
    return link_loss_checks(load_show(SHOWCASE), ("px4", "ardupilot"))


def test_showcase_passes_link_loss_with_the_default_policy(showcase_checks):
    rep, reports = showcase_checks
    assert rep.checks == ["link_loss"] and rep.findings == [], [f.message for f in rep.findings]
    for ap, r in reports.items():
        assert r.action == "rtl" and r.safe, r.message()
        assert r.forecast.min_distance_m >= 3.0  # safety.min_distance_m, and rho_min 1.5
        alt = r.forecast.rtl.altitudes_m
        assert alt.max() <= 58.0  # the geofence ceiling 60 less its margin 2
        assert 0 < r.forecast.rtl.land_delay_s <= 60, ap
    fig = rep.figures["link_loss"]
    assert set(fig["per_autopilot"]) == {"px4", "ardupilot"} and fig["verdict"] == "ok"


def test_landing_in_place_is_refused_for_the_showcase_naming_the_layered_return(tmp_path):
    text = SHOWCASE.read_text().replace("safety:\n", "safety:\n  link_loss: {action: land}\n")
    path = tmp_path / "land.yaml"
    path.write_text(text)
    show = load_show(path)
    r = link_loss_report(show, autopilot="px4")
    assert r.action == "land" and r.verdict == "collision"  # the sphere's columns: 1.14 m
    assert r.forecast.min_distance_m < 1.5 and r.any_safe
    f = r.finding()
    assert f is not None and f.check == "link_loss" and f.limit == 1.5
    assert "safety.link_loss.action: rtl keeps" in f.message
    assert set(r.alternatives) == {"land", "rtl"} and r.alternatives["rtl"] >= 3.0


def test_failsafe_wanted_per_drone_is_the_designed_layer(showcase_checks):
    _, reports = showcase_checks
    show = load_show(SHOWCASE)
    r = reports["px4"]
    wanted = failsafe_wanted(show, r)
    assert len(wanted) == show.n
    assert [w["RTL_RETURN_ALT"] for w in wanted] == pytest.approx(
        r.forecast.rtl.altitudes_m.tolist())
    assert {w["RTL_LAND_DELAY"] for w in wanted} == {r.forecast.rtl.land_delay_s}


def test_triangle_forecast_and_message():
    rep = link_loss_report(load_show(TRIANGLE), autopilot="px4", every_s=2.0)
    assert rep.action == "rtl" and rep.safe and rep.finding() is None
    assert rep.forecast.min_distance_m == pytest.approx(5.0, abs=0.05)  # the homes' spacing
    assert "link_loss rtl" in rep.message()


class _Params:
    """A stand-in for FleetParams recording what is set (the real one needs a fleet)."""

    def __init__(self) -> None:
        self.values: dict[tuple[int, int], dict[str, float]] = {}

    def read(self, wanted):
        pass

    def set(self, wanted):
        for k, kv in wanted.items():
            self.values.setdefault(k, {}).update(kv)

    def get(self, key, name):
        return self.values.get(key, {}).get(name)


def test_apply_failsafe_sets_each_vehicle_its_own_layer():
    p = _Params()
    plan = RtlPlan(np.array([15.0, 18.0]), 9.0)
    checks = apply_failsafe(cast("FleetParams", p), [(0, 1), (0, 2)], ["px4", "ardupilot"],
                            ["a", "b"],
                            replace(LinkLossPolicy(), action="rtl"), plan)
    assert all(c.ok for c in checks)
    assert p.values[(0, 1)]["RTL_RETURN_ALT"] == 15.0
    assert p.values[(0, 2)]["RTL_ALT"] == 1800.0 and p.values[(0, 2)]["RTL_LOIT_TIME"] == 9000.0
