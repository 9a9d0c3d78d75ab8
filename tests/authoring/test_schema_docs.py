"""Every key of the show file has a description; limits and safety say which is which."""

from __future__ import annotations

import json
import re

from typer.testing import CliRunner

from showctl.cli import app


def _schema() -> dict[str, object]:
    r = CliRunner().invoke(app, ["schema"])
    assert r.exit_code == 0, r.output
    out: dict[str, object] = json.loads(r.stdout)
    return out


def _props(schema: dict[str, object]) -> dict[tuple[str, str], dict[str, object]]:
    models = {"ShowFile": schema, **schema["$defs"]}  # type: ignore[dict-item]
    return {(m, k): v for m, d in models.items() for k, v in d.get("properties", {}).items()}


def test_every_key_has_a_description_with_its_unit() -> None:
    props = _props(_schema())
    missing = sorted(f"{m}.{k}" for (m, k), v in props.items() if not v.get("description"))
    assert not missing, missing
    unit = re.compile(r"(m/s\^2|m/s|\bm\b|\bs\b|deg|1/s|percent|count|0\.\.255)")
    for (m, k), v in props.items():
        if re.search(r"_(m|s|m_s|m_s2|deg|pct)$", k):
            assert unit.search(str(v["description"])), f"{m}.{k}: {v['description']}"


def test_limits_and_safety_name_each_other() -> None:
    props = _props(_schema())
    for q in ("horizontal_speed_m_s", "vertical_speed_m_s", "accel_m_s2"):
        lim = str(props[("LimitsModel", f"max_{q}")]["description"])
        saf = str(props[("SafetyModel", f"allowed_{q}")]["description"])
        assert lim.count("VEHICLE LIMIT") == 1 and f"safety.allowed_{q}" in lim, lim
        assert saf.count("PREFLIGHT THRESHOLD") == 1 and f"limits.max_{q}" in saf, saf
    # the two blocks never share a key name (#11: impossible to mistake)
    lim_keys = {k for (m, k) in props if m == "LimitsModel"}
    saf_keys = {k for (m, k) in props if m == "SafetyModel"}
    assert not lim_keys & saf_keys, lim_keys & saf_keys
