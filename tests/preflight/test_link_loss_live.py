"""``showctl preflight SHOW --udp ...`` reads each vehicle's failsafe parameters and holds them
against the show's link-loss policy: a line per vehicle, a ``failsafe`` finding where they
differ (real loopback sockets, the emulator)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from showctl.cli import app
from showctl.show import load_show

ROOT = Path(__file__).resolve().parents[2]
TRIANGLE = ROOT / "shows" / "paper_triangle.yaml"


@pytest.mark.timeout(120)
def test_preflight_reads_the_vehicles_failsafe_against_the_policy(tmp_path: Path) -> None:
    from showctl.link.sitl_adapter import emulator_config
    from showctl.preflight.live import failsafe_wanted, link_loss_report
    from sitl import Emulator

    show = load_show(TRIANGLE)
    cfg = emulator_config(show, flavor="px4", gps_fix_delay_s=0.2, ekf_ready_delay_s=0.2)
    out = tmp_path / "pf.json"
    with Emulator(cfg) as emu:
        ports = emu.ports
        args = ["preflight", str(TRIANGLE), "--flavor", "px4", "--udp",
                f"127.0.0.1:{ports[0]}-{ports[-1]}", "--timeout", "5", "--json", str(out)]
        stock = CliRunner().invoke(app, args)
        assert stock.exit_code == 1, stock.output
        data = json.loads(out.read_text())
        bad = [f for f in data["findings"] if f["check"] == "failsafe"]
        assert sorted(f["drones"][0] for f in bad) == [1, 2, 3]
        assert all("COM_OBL_RC_ACT reads 0 (wanted 3)" in f["message"] for f in bad)
        assert stock.output.count(": DIFFERS: ") == 3
        # the vehicles set as fly sets them (the designed layer of each): no finding, ok lines
        wanted = failsafe_wanted(show, link_loss_report(show, autopilot="px4"))
        with emu.lock:
            for i, w in enumerate(wanted):
                emu.params.values[i].update(w)
        ready = CliRunner().invoke(app, args)
    assert ready.exit_code == 0, ready.output
    data = json.loads(out.read_text())
    assert "failsafe" in data["checks"] and "link_loss" in data["checks"]
    rows = data["figures"]["failsafe"]
    assert [r["drone"] for r in rows] == [1, 2, 3] and all(r["ok"] for r in rows)
    assert rows[0]["read_back"]["RTL_RETURN_ALT"] == wanted[0]["RTL_RETURN_ALT"]
    assert ready.output.count(": ok: ") == 3 and "RTL_LAND_DELAY" in ready.output
