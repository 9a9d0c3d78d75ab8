"""effective_limits: the one copy of min(safety, limits), field by field."""

from __future__ import annotations

import copy
import dataclasses

import pytest

from showctl.show import load_show_dict
from showctl.show.limits import EffectiveLimits, effective_limits

from ._corpus import BASE


def limits_of(limits: dict[str, float], safety: dict[str, float]) -> EffectiveLimits:
    raw = copy.deepcopy(BASE)
    raw["limits"] = limits
    raw["safety"] = safety
    return effective_limits(load_show_dict(raw, path="<t>"))


def test_defaults_take_the_safety_figures_where_they_are_lower() -> None:
    eff = effective_limits(load_show_dict(copy.deepcopy(BASE), path="<t>"))
    # defaults: limits 8 m/s, 4 m/s^2 every axis; safety 8 m/s horizontal, 2 m/s vertical, 4 m/s^2
    assert eff == EffectiveLimits(
        max_horizontal_speed_m_s=8.0,
        max_vertical_speed_m_s=2.0,
        max_accel_m_s2=4.0,
        max_horizontal_accel_m_s2=4.0,
        max_vertical_accel_m_s2=4.0,
        climb_speed_m_s=2.0,
    )
    assert not eff.horizontal_accel_binds and not eff.vertical_accel_binds


def test_vehicle_limits_win_where_they_are_lower() -> None:
    eff = limits_of(
        {"max_horizontal_speed_m_s": 5, "max_vertical_speed_m_s": 1.5, "max_accel_m_s2": 3,
         "max_horizontal_accel_m_s2": 2.5, "max_vertical_accel_m_s2": 1},
        {"allowed_horizontal_speed_m_s": 7, "allowed_vertical_speed_m_s": 2,
         "allowed_accel_m_s2": 3.5},
    )
    assert eff.max_horizontal_speed_m_s == 5.0
    assert eff.max_vertical_speed_m_s == 1.5
    assert eff.climb_speed_m_s == 1.5
    assert eff.max_accel_m_s2 == 3.0
    assert eff.max_horizontal_accel_m_s2 == 2.5
    assert eff.max_vertical_accel_m_s2 == 1.0
    assert eff.horizontal_accel_binds and eff.vertical_accel_binds


def test_total_speed_caps_both_axes_but_not_the_climb() -> None:
    eff = limits_of(
        {"max_speed_m_s": 1.2, "max_horizontal_speed_m_s": 8, "max_vertical_speed_m_s": 3},
        {"allowed_horizontal_speed_m_s": 8, "allowed_vertical_speed_m_s": 2},
    )
    assert eff.max_horizontal_speed_m_s == 1.2
    assert eff.max_vertical_speed_m_s == 1.2
    # the takeoff climb and the battery estimate never applied max_speed_m_s
    assert eff.climb_speed_m_s == 2.0


def test_axis_accel_above_the_3d_limit_does_not_bind() -> None:
    eff = limits_of({"max_accel_m_s2": 3, "max_horizontal_accel_m_s2": 6},
                    {"allowed_accel_m_s2": 4})
    assert eff.max_accel_m_s2 == 3.0
    assert eff.max_horizontal_accel_m_s2 == 3.0
    assert not eff.horizontal_accel_binds


def test_frozen() -> None:
    eff = effective_limits(load_show_dict(copy.deepcopy(BASE), path="<t>"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(eff, "max_accel_m_s2", 1.0)  # noqa: B010 - a plain assignment would not type-check
