"""`showctl simulate`, `gains`, `sweep` through the real CLI app (files in tmp_path)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from showctl.cli import app

SHOWS = Path(__file__).resolve().parents[2] / "shows"
PAPER = str(SHOWS / "paper_triangle.yaml")
runner = CliRunner()

CONTRACT_KEYS = {
    "final_formation_error_m", "min_inter_drone_distance_m", "time_to_formation_s",
    "mean_control_effort", "max_tracking_error_m", "peak_avoidance_accel_m_s2",
    "formation_coherence", "collisions", "drones", "steps", "dt_s", "wall_s",
}


def _unstable_show(tmp_path: Path) -> Path:
    raw = yaml.safe_load(Path(PAPER).read_text())
    raw["drones"] = 12
    raw["graph"] = {"kind": "directed-ring"}
    raw["initial"] = [[3.0 * i, 0.0] for i in range(12)]
    raw["formations"] = [{"t": 0, "offsets": [[3.0 * i, 5.0] for i in range(12)]}]
    raw["controller"] = {"k1": 5.0, "k2": 0.2, "anchoring": {"enabled": False}}
    raw.pop("lights", None)
    p = tmp_path / "unstable.yaml"
    p.write_text(yaml.safe_dump(raw))
    return p


@pytest.mark.timeout(60)
def test_simulate_paper_writes_json_plot_and_trajectories(tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    png = tmp_path / "f.png"
    npz = tmp_path / "t.npz"
    r = runner.invoke(app, ["simulate", PAPER, "--json", str(out), "--plot", str(png),
                            "--trajectory", str(npz)])
    assert r.exit_code == 0, r.output
    assert "paper Table 3, with avoidance" in r.output
    assert "min inter-drone distance (m)" in r.output
    doc = json.loads(out.read_text())
    assert CONTRACT_KEYS <= set(doc)
    assert doc["drones"] == 3 and doc["steps"] == 1500 and doc["dt_s"] == 0.02
    assert doc["final_formation_error_m"] < 1e-3
    assert doc["paper"]["min_inter_drone_distance_m"] == 1.25
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    z = np.load(npz)
    assert z["pos_enu_m"].shape == (1501, 3, 3)
    assert z["t_s"][-1] == pytest.approx(30.0)
    csv = tmp_path / "t.csv"
    r = runner.invoke(app, ["simulate", PAPER, "--no-avoidance", "--dt", "0.05",
                            "--trajectory", str(csv)])
    assert r.exit_code == 0, r.output
    assert "consensus only" in r.output
    rows = csv.read_text().splitlines()
    assert rows[0].startswith("t_s,drone,x_m")
    assert len(rows) == 1 + 601 * 3


def test_outputs_are_atomic_on_error(tmp_path: Path) -> None:
    out = tmp_path / "m.json"
    r = runner.invoke(app, ["simulate", PAPER, "--json", str(out), "--trajectory",
                            str(tmp_path / "t.txt")])
    assert r.exit_code == 2
    assert "expected a .npz or .csv" in r.output
    assert list(tmp_path.iterdir()) == []  # nothing written, not even the JSON
    r = runner.invoke(app, ["simulate", str(_unstable_show(tmp_path)), "--json", str(out)])
    assert r.exit_code == 1
    assert "do not stabilise" in r.output
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    r = runner.invoke(app, ["simulate", PAPER, "--plot", str(tmp_path / "no" / "f.png")])
    assert r.exit_code == 2 and "does not exist" in r.output
    r = runner.invoke(app, ["simulate", str(tmp_path / "missing.yaml")])
    assert r.exit_code == 2 and "Traceback" not in r.output
    r = runner.invoke(app, ["simulate", PAPER, "--dt", "0"])
    assert r.exit_code == 2 and "--dt" in r.output
    assert "Traceback" not in r.output


def test_gains_command(tmp_path: Path) -> None:
    r = runner.invoke(app, ["gains", PAPER, "--json", str(tmp_path / "g.json")])
    assert r.exit_code == 0, r.output
    assert "alpha = 1.5" in r.output
    assert "FAILS" in r.output  # the paper's printed LMI, for its own gains
    assert "STABLE" in r.output
    doc = json.loads((tmp_path / "g.json").read_text())
    assert doc["stable"] is True
    assert doc["settling_time_s"] == pytest.approx(11.01, abs=0.01)
    assert doc["paper_lmi"]["printed_holds"] is False
    r = runner.invoke(app, ["gains", str(_unstable_show(tmp_path))])
    assert r.exit_code == 1
    assert "NOT STABLE" in r.output and "do not stabilise" in r.output
    r = runner.invoke(app, ["gains", str(SHOWS / "antipodal_12.yaml")])
    assert r.exit_code == 0 and "(auto)" in r.output and "Li, Duan, Chen, Huang" in r.output


@pytest.mark.timeout(60)
def test_sweep_paper_table5_layout(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    r = runner.invoke(app, ["sweep", PAPER, "--set", "controller.avoidance.b=5,10,20",
                            "--dt", "0.05", "--json", str(out)])
    assert r.exit_code == 0, r.output
    assert "Table 5" in r.output
    lines = [ln for ln in r.output.splitlines() if ln[:2] in ("5 ", "10", "20")]
    assert len(lines) == 3
    rows = json.loads(out.read_text())["rows"]
    assert [row["values"]["controller.avoidance.b"] for row in rows] == [5, 10, 20]
    assert rows[0]["paper"]["min_inter_drone_distance_m"] == 1.1
    from showctl.cli.simulate_cmds import parse_set

    assert parse_set("limits.max_accel_m_s2=4,1e6, 2.5") == (
        ["limits", "max_accel_m_s2"], [4, 1e6, 2.5])
    r = runner.invoke(app, ["sweep", PAPER, "--set", "controller.avoidance.b"])
    assert r.exit_code == 2 and "KEY.PATH=V1,V2" in r.output
    r = runner.invoke(app, ["sweep", PAPER, "--set", "controller.avoidance.b=-1"])
    assert r.exit_code == 2  # the show file's own validation, one line
    assert "Traceback" not in r.output
