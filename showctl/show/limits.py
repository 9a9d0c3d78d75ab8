"""Effective limits of a show: the lower of the ``safety`` thresholds and the vehicle ``limits``.

The one copy of ``min(safety, limits)``: preflight's static and closed-loop checks, the battery
estimate and fly's takeoff climb read these figures instead of combining the two blocks themselves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from showctl.show.model import LimitsSpec, SafetySpec, Show


@dataclass(frozen=True)
class EffectiveLimits:
    """The limits a show must keep, m/s and m/s^2.

    Attributes
    ----------
    max_horizontal_speed_m_s
        ``min(safety.allowed_horizontal_speed_m_s, limits.max_horizontal_speed_m_s,
        limits.max_speed_m_s)``: horizontal speed (norm of x, y).
    max_vertical_speed_m_s
        ``min(safety.allowed_vertical_speed_m_s, limits.max_vertical_speed_m_s,
        limits.max_speed_m_s)``: vertical speed (magnitude of z).
    max_accel_m_s2
        ``min(safety.allowed_accel_m_s2, limits.max_accel_m_s2)``: acceleration (3D norm).
    max_horizontal_accel_m_s2
        ``min(max_accel_m_s2, limits.max_horizontal_accel_m_s2)``: the vehicle's horizontal
        acceleration limit, when it is lower than the 3D one (``safety`` has no per-axis figure).
    max_vertical_accel_m_s2
        ``min(max_accel_m_s2, limits.max_vertical_accel_m_s2)``: likewise, vertical.
    climb_speed_m_s
        ``min(safety.allowed_vertical_speed_m_s, limits.max_vertical_speed_m_s)``: the vertical
        speed of the takeoff climb and the landing descent (flown straight up and down; not capped
        by ``limits.max_speed_m_s``, as fly and the battery estimate have always computed it).
    """

    max_horizontal_speed_m_s: float
    max_vertical_speed_m_s: float
    max_accel_m_s2: float
    max_horizontal_accel_m_s2: float
    max_vertical_accel_m_s2: float
    climb_speed_m_s: float

    @property
    def horizontal_accel_binds(self) -> bool:
        """True when the vehicle's horizontal acceleration limit is below the 3D one."""
        return self.max_horizontal_accel_m_s2 < self.max_accel_m_s2

    @property
    def vertical_accel_binds(self) -> bool:
        """True when the vehicle's vertical acceleration limit is below the 3D one."""
        return self.max_vertical_accel_m_s2 < self.max_accel_m_s2


def effective_limits(show: Show) -> EffectiveLimits:
    """The :class:`EffectiveLimits` of a validated show."""
    return limits_of(show.safety, show.limits)


def limits_of(s: SafetySpec, lim: LimitsSpec) -> EffectiveLimits:
    """The :class:`EffectiveLimits` of a ``safety`` and a ``limits`` block (before the show is
    built: the planner of ``t: auto`` needs them)."""
    accel = min(float(s.allowed_accel_m_s2), float(lim.max_accel_m_s2))
    return EffectiveLimits(
        max_horizontal_speed_m_s=min(
            float(s.allowed_horizontal_speed_m_s),
            float(lim.max_horizontal_speed_m_s),
            float(lim.max_speed_m_s),
        ),
        max_vertical_speed_m_s=min(
            float(s.allowed_vertical_speed_m_s),
            float(lim.max_vertical_speed_m_s),
            float(lim.max_speed_m_s),
        ),
        max_accel_m_s2=accel,
        max_horizontal_accel_m_s2=min(accel, float(lim.max_horizontal_accel_m_s2)),
        max_vertical_accel_m_s2=min(accel, float(lim.max_vertical_accel_m_s2)),
        climb_speed_m_s=min(float(s.allowed_vertical_speed_m_s),
                            float(lim.max_vertical_speed_m_s)),
    )


def binding_key(show: Show, quantity: str) -> str:
    """The key whose value is the effective limit of ``quantity`` (``horizontal_speed``,
    ``vertical_speed``, ``acceleration``, ``horizontal_accel``, ``vertical_accel``), with what it
    is, for messages that name the key to change: e.g. ``"safety.allowed_vertical_speed_m_s (the
    preflight threshold)"``. On a tie the ``safety`` key is named."""
    s, lim = show.safety, show.limits
    cands: dict[str, list[tuple[str, float]]] = {
        "horizontal_speed": [("safety.allowed_horizontal_speed_m_s",
                              s.allowed_horizontal_speed_m_s),
                             ("limits.max_horizontal_speed_m_s", lim.max_horizontal_speed_m_s),
                             ("limits.max_speed_m_s", lim.max_speed_m_s)],
        "vertical_speed": [("safety.allowed_vertical_speed_m_s", s.allowed_vertical_speed_m_s),
                           ("limits.max_vertical_speed_m_s", lim.max_vertical_speed_m_s),
                           ("limits.max_speed_m_s", lim.max_speed_m_s)],
        "acceleration": [("safety.allowed_accel_m_s2", s.allowed_accel_m_s2),
                         ("limits.max_accel_m_s2", lim.max_accel_m_s2)],
        "horizontal_accel": [("limits.max_horizontal_accel_m_s2",
                              lim.max_horizontal_accel_m_s2)],
        "vertical_accel": [("limits.max_vertical_accel_m_s2", lim.max_vertical_accel_m_s2)],
    }
    key, _ = min(cands[quantity], key=lambda kv: float(kv[1]))  # min keeps the first of ties
    what = "the preflight threshold" if key.startswith("safety.") else "the vehicle limit"
    return f"{key} ({what})"
