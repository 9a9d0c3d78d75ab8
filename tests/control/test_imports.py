"""Importing the control core (and the simulator) pulls in no pymavlink, typer or matplotlib."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.timeout(60)
@pytest.mark.parametrize("module", ["showctl.control", "showctl.sim", "showctl.metrics"])
def test_import_hygiene(module: str) -> None:
    code = (
        f"import sys, {module}\n"
        "bad = [m for m in ('pymavlink', 'typer', 'matplotlib', 'mavsdk') if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{module} imported {out.stdout.strip()}"
