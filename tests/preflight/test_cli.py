"""``showctl preflight``: exit codes, table, JSON (atomic), Monte Carlo options."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from showctl.cli import app

ROOT = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"


@pytest.mark.timeout(60)
def test_safe_show_exits_0_with_json(tmp_path: Path) -> None:
    out = tmp_path / "pf.json"
    r = CliRunner().invoke(app, ["preflight", str(ROOT / "shows" / "paper_triangle.yaml"),
                                 "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "PASS" in r.output
    data = json.loads(out.read_text())
    assert data["passed"] is True and data["findings"] == []
    assert "min_distance" in data["checks"] and "sim_collision" in data["checks"]
    assert data["figures"]["min_distance_m"] == pytest.approx(10.0, abs=1e-3)
    assert [p.name for p in tmp_path.iterdir()] == ["pf.json"]  # no temporary left behind


@pytest.mark.timeout(60)
def test_unsafe_show_exits_1_with_table_and_json(tmp_path: Path) -> None:
    out = tmp_path / "pf.json"
    r = CliRunner().invoke(app, ["preflight", str(DATA / "close_pass_between_samples.yaml"),
                                 "--json", str(out), "--no-sim"])
    assert r.exit_code == 1, r.output
    head = next(line for line in r.output.splitlines() if line.startswith("check"))
    for col in ("check", "drones", "t (s)", "value", "limit", "message"):
        assert col in head
    row = next(line for line in r.output.splitlines() if line.startswith("min_distance"))
    assert "1, 2" in row and "15.125" in row and "0.3 m" in row and "0.5 m" in row
    data = json.loads(out.read_text())
    assert data["passed"] is False and data["failed"] == ["min_distance"]
    f = data["findings"][0]
    assert f["check"] == "min_distance" and f["drones"] == [1, 2]
    assert f["t_s"] == pytest.approx(15.125, abs=1e-3)
    assert f["value"] == pytest.approx(0.3, abs=1e-3) and f["limit"] == 0.5
    assert f["unit"] == "m" and f["message"]


@pytest.mark.timeout(60)
def test_bad_input_exits_2(tmp_path: Path) -> None:
    r = CliRunner().invoke(app, ["preflight", str(tmp_path / "missing.yaml")])
    assert r.exit_code == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\ndrones: 2\nformations: []\nduration_s: 5\n")
    r = CliRunner().invoke(app, ["preflight", str(bad)])
    assert r.exit_code == 2
    assert "Traceback" not in r.output
    r = CliRunner().invoke(app, ["preflight", str(ROOT / "shows" / "paper_triangle.yaml"),
                                 "--flavor", "dji"])
    assert r.exit_code == 2


@pytest.mark.timeout(120)
def test_trials_report_the_worst_trial(tmp_path: Path) -> None:
    out = tmp_path / "pf.json"
    args = ["preflight", str(ROOT / "shows" / "paper_triangle.yaml"), "--trials", "3",
            "--seed", "5", "--json", str(out)]
    r = CliRunner().invoke(app, args)
    assert r.exit_code in (0, 1), r.output
    mc = json.loads(out.read_text())["figures"]["monte_carlo"]
    assert mc["trials"] == 3 and mc["seed"] == 5
    for key in ("min_distance_m", "collisions", "max_horizontal_speed_m_s", "max_accel_m_s2"):
        assert 0 <= mc["worst"][key]["trial"] < 3
    first = mc["worst"]
    r2 = CliRunner().invoke(app, args)
    assert json.loads(out.read_text())["figures"]["monte_carlo"]["worst"] == first  # seeded
    assert r2.exit_code == r.exit_code


def _two_drone_show(tmp_path: Path) -> Path:
    """Two drones with fixed sysids 6 m apart, anchored at the emulator's default home."""
    path = tmp_path / "two.yaml"
    path.write_text(
        "version: 1\ndrones: [{id: 1, sysid: 1}, {id: 2, sysid: 2}]\naltitude_m: 10\n"
        "origin: {lat: 47.397742, lon: 8.545594, alt_m: 488.0}\n"
        "formations: [{t: 0, offsets: [[0, 0, 0], [6, 0, 0]]}]\nduration_s: 10\n"
    )
    return path


@pytest.mark.timeout(60)
def test_live_option_against_the_emulator(tmp_path: Path) -> None:
    """``--udp`` runs the live checks: a vehicle with a low battery is refused."""
    from showctl.link.sitl_adapter import emulator_config
    from showctl.show import load_show
    from sitl import Emulator
    from sitl.faults import FaultConfig

    path = _two_drone_show(tmp_path)
    show = load_show(path)
    cfg = emulator_config(show, flavor="px4", gps_fix_delay_s=0.2, ekf_ready_delay_s=0.2,
                          faults=FaultConfig(battery_failsafe_at_s={1: 0.0}))
    emu = Emulator(cfg)
    ports = emu.ports
    out = tmp_path / "pf.json"
    with emu:
        r = CliRunner().invoke(app, ["preflight", str(path), "--no-sim", "--udp",
                                     f"127.0.0.1:{ports[0]}-{ports[-1]}", "--timeout", "2",
                                     "--json", str(out)])
    assert r.exit_code == 1, r.output
    data = json.loads(out.read_text())
    assert [(f["check"], f["drones"]) for f in data["findings"]] == [("battery_level", [2])]
    assert data["figures"]["vehicles_heard"] == 2
    assert "battery_level" in data["checks"] and "gps_fix" in data["checks"]


@pytest.mark.timeout(60)
def test_live_option_over_tcp_against_ardupilot_emulator(tmp_path: Path) -> None:
    """``--tcp`` (ArduPilot SITL style, 5760 + 10 i): a vehicle off its slot is refused."""
    from showctl.link.sitl_adapter import emulator_config
    from showctl.show import load_show
    from sitl import Emulator, free_tcp_ports

    path = _two_drone_show(tmp_path)
    show = load_show(path)
    tcp0 = free_tcp_ports(2)[0]
    start = show.initial_enu_m.copy()
    start[1, 0] += 5.0  # drone 2's vehicle stands 5 m east of its slot (tolerance 2 m)
    cfg = emulator_config(show, flavor="ardupilot", gps_fix_delay_s=0.2, ekf_ready_delay_s=0.2,
                          tcp_base_port=tcp0, start_enu_m=start)
    out = tmp_path / "pf.json"
    with Emulator(cfg) as emu:
        ports = emu.tcp_ports
        spec = ",".join(f"127.0.0.1:{p}" for p in ports)
        r = CliRunner().invoke(app, ["preflight", str(path), "--no-sim", "--tcp", spec,
                                     "--timeout", "5", "--json", str(out)])
    assert r.exit_code == 1, r.output
    data = json.loads(out.read_text())
    assert [(f["check"], f["drones"]) for f in data["findings"]] == [("slot", [2])]
    assert data["figures"]["vehicles_heard"] == 2
