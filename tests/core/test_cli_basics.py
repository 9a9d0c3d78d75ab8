"""CLI basics: version, schema, validate of the shipped shows, no traceback on bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from showctl import __version__
from showctl.cli import app

ROOT = Path(__file__).resolve().parents[2]
runner = CliRunner()


def test_version() -> None:
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0
    assert __version__ in r.output


def test_schema_is_a_json_schema_of_the_show_file() -> None:
    r = runner.invoke(app, ["schema"])
    assert r.exit_code == 0
    doc = json.loads(r.output)
    assert doc["type"] == "object"
    assert {"version", "drones", "formations", "duration_s"} <= set(doc["required"])
    assert "controller" in doc["properties"] and "safety" in doc["properties"]


def test_validate_every_shipped_show() -> None:
    shows = sorted(str(p) for p in (ROOT / "shows").glob("*.yaml"))
    assert shows
    r = runner.invoke(app, ["validate", *shows])
    assert r.exit_code == 0, r.output
    assert r.output.count(": ok: ") == len(shows)
    assert "alpha 1.5" in r.output  # the paper's directed 3-ring: 1 - cos(120 deg)


@pytest.mark.timeout(60)
def test_console_script_and_module_entry_point(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "version: 1\ndrones: 2\nformations: [{t: 0, offsets: [[0, 0]]}]\nduration_s: 5\n"
    )
    exe = shutil.which("showctl")
    cmds = [[sys.executable, "-m", "showctl", "validate", str(bad)]]
    if exe:
        cmds.append([exe, "validate", str(bad)])
    for cmd in cmds:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=50)
        assert p.returncode == 2
        assert "Traceback" not in p.stderr
        assert f"{bad}:3: formations[0].offsets: expected 2 rows (one per drone), got 1" in p.stderr
