"""`showctl fly` command line: bad options are one clear line and exit code 2, nothing flies."""

from __future__ import annotations

import json

import pytest
from flyharness import DATA
from typer.testing import CliRunner

from showctl.cli import app

SHOW = str(DATA / "triangle_short.yaml")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ([SHOW], "no vehicles"),
        ([SHOW, "--udp", "14542-14540"], "port range"),
        ([SHOW, "--udp", "abc"], "bad port"),
        ([SHOW, "--tcp", "5760"], "expected HOST:PORT"),
        ([SHOW, "--udp", "127.0.0.1:29999", "--signing-key", "abcd"], "signing-key"),
        ([SHOW, "--udp", "127.0.0.1:29999", "--flavor", "inav"], "--flavor"),
        ([SHOW, "--udp", "127.0.0.1:29999", "--setpoint", "jerk"], "--setpoint"),
        ([SHOW, "--sitl", "--udp", "127.0.0.1:29999"], "without --udp"),
        ([SHOW, "--sitl", "x"], "vehicle count"),
        ([SHOW, "--sitl", "2"], "at least"),
        ([SHOW, "5"], "goes with --sitl"),
        (
            [SHOW, "--udp", "127.0.0.1:29999", "--backend", "mavsdk", "--signing-key", "00" * 32],
            "signing",
        ),
        ([SHOW, "--tcp", "127.0.0.1:5760", "--backend", "mavsdk"], "--udp only"),
        ([SHOW, "--udp", "127.0.0.1:29999", "--backend", "grpc"], "--backend"),
    ],
)
def test_bad_options_are_one_clear_line(args, needle):
    res = CliRunner().invoke(app, ["fly", *args])
    out = res.output + (res.stderr if hasattr(res, "stderr") else "")
    assert res.exit_code == 2, out
    assert needle in out
    assert "Traceback" not in out


@pytest.mark.timeout(30)
def test_missing_vehicles_exit_1_with_reason(tmp_path):
    res = CliRunner().invoke(
        app,
        [
            "fly",
            SHOW,
            "--udp",
            "127.0.0.1:29998",
            "--yes",
            "--discover-timeout",
            "1",
            "--json",
            str(tmp_path / "r.json"),
        ],
    )
    out = res.output + (res.stderr if hasattr(res, "stderr") else "")
    assert res.exit_code == 1, out
    assert "discovery timed out" in out and "nothing was armed" in out
    assert "refused" in (tmp_path / "r.json").read_text()


@pytest.mark.timeout(120)
@pytest.mark.parametrize("flag", ["--no-anchoring", "--anchoring"])
def test_anchoring_flag_chooses_the_law_flown(tmp_path, flag):
    # the show file says consensus only; fly anchors unless told --no-anchoring
    out = tmp_path / "r.json"
    res = CliRunner().invoke(app, ["fly", SHOW, "--sitl", "--yes", flag, "--json", str(out)])
    assert res.exit_code == 0, res.output
    rep = json.loads(out.read_text())
    assert rep["outcome"] == "completed"
    assert rep["anchored"] is (flag == "--anchoring")
    assert rep["collisions"] == 0
    assert rep["final_formation_error_m"] < 0.5
