"""The validated show: plain frozen dataclasses with numpy arrays, trusted downstream.

Everything is in SI units, show frame ENU (x east, y north, z up, m) unless named otherwise.
Drone numbers in user-facing text are 1-based; arrays are 0-based.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from showctl.frames import GeoOrigin
from showctl.show.reference import Lights, Reference


@dataclass(frozen=True)
class DroneSpec:
    """One drone. ``id`` is 1-based; ``sysid`` the MAVLink system id of its vehicle, if fixed."""

    id: int
    sysid: int | None = None
    network: int = 0
    start_enu_m: np.ndarray | None = None


@dataclass(frozen=True)
class GraphSpec:
    """The communication graph as written in the file.

    Attributes
    ----------
    kind
        ``explicit``, ``directed-ring``, ``ring``, ``complete`` or ``knn``.
    k
        Neighbours per drone for ``knn`` (capped at N - 1).
    edges
        1-based ``(i, j)`` pairs, i receives from j, as written (explicit only).
    """

    kind: str
    k: int = 6
    edges: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class AvoidanceSpec:
    """APF avoidance: repulsion scale ``b`` (m^2/s^2), distances (m), tangential gain (1/s).

    ``method`` ``"apf"`` (the seed paper's law) or ``"barrier"`` (through the safety filter of
    ``showctl.control.safety``, which keeps ``keep_m`` (None: ``rho_min``) plus ``margin_m``
    assuming the vehicle response ``lag_s``, ``latency_s``).
    """

    enabled: bool = True
    b: float = 10.0
    rho_min: float = 1.0
    d: float = 3.0
    delta: float = 1.0
    method: Literal["apf", "barrier"] = "apf"
    keep_m: float | None = None
    lag_s: float = 0.5
    latency_s: float = 0.1
    margin_m: float = 0.0


@dataclass(frozen=True)
class AnchoringSpec:
    """Pinning to the absolute reference: gain ``k_p``; ``pinned`` 1-based ids or ``"all"``."""

    enabled: bool = True
    k_p: float = 1.0
    pinned: Literal["all"] | tuple[int, ...] = "all"

    def pin_mask(self, n: int) -> np.ndarray:
        """``(n,)`` bool: which drones are pinned to the reference (all False when disabled)."""
        m = np.zeros(n, dtype=bool)
        if not self.enabled:
            return m
        if self.pinned == "all":
            m[:] = True
        else:
            m[np.asarray(self.pinned, dtype=int) - 1] = True
        return m


@dataclass(frozen=True)
class ControllerSpec:
    """Consensus gains (``k1`` 1/s^2, ``k2`` 1/s, ``k3`` 1/s^3 or None) and the law's options.

    ``gains == "auto"`` means k1, k2 (and k3 if ``integral``) are to be designed by
    ``showctl.control.gains``; then ``k1``/``k2`` are None here.
    """

    gains: Literal["manual", "auto"]
    k1: float | None
    k2: float | None
    k3: float | None
    avoidance: AvoidanceSpec
    anchoring: AnchoringSpec


@dataclass(frozen=True)
class LimitsSpec:
    """Vehicle limits the controller saturates to (m/s, m/s^2)."""

    max_speed_m_s: float = 8.0
    max_accel_m_s2: float = 4.0
    max_horizontal_speed_m_s: float = 8.0
    max_vertical_speed_m_s: float = 8.0
    max_horizontal_accel_m_s2: float = 4.0
    max_vertical_accel_m_s2: float = 4.0


@dataclass(frozen=True)
class GeofenceSpec:
    """Geofence: polygon ``(K, 2)`` in the show frame (x, y m), ceiling (m, z), margin (m)."""

    polygon_enu_m: np.ndarray | None
    ceiling_m: float | None
    margin_m: float = 2.0


@dataclass(frozen=True)
class LinkLossSpec:
    """What each vehicle does by itself when the ground station is lost (``safety.link_loss``;
    see :mod:`showctl.flight.failsafe`): ``rtl`` (the default) home at per-vehicle layers (on
    the grid ``rtl_base_m`` + k ``rtl_step_m``, m), or ``land`` where it is, after ``timeout_s``
    without setpoints."""

    action: Literal["land", "rtl"] = "rtl"
    timeout_s: float = 1.0
    rtl_base_m: float = 15.0
    rtl_step_m: float = 3.0


@dataclass(frozen=True)
class SafetySpec:
    """Safety thresholds (defaults: Skybrush Studio's). Distances m, speeds m/s, times s."""

    min_distance_m: float = 3.0
    max_altitude_m: float = 150.0
    allowed_horizontal_speed_m_s: float = 8.0
    allowed_vertical_speed_m_s: float = 2.0
    allowed_accel_m_s2: float = 4.0
    min_nav_altitude_m: float = 2.5
    geofence: GeofenceSpec | None = None
    geofence_action: Literal["land-vehicle", "land-all"] = "land-vehicle"
    battery_flight_time_s: float = 900.0
    min_battery_pct: float = 30.0
    slot_tolerance_m: float = 2.0
    formation_tolerance_m: float = 0.5
    vehicle_radius_m: float = 0.25
    landing: Literal["land", "rtl"] = "land"
    link_loss: LinkLossSpec = LinkLossSpec()


@dataclass(frozen=True)
class Keyframe:
    """Offsets ``(N, 3)`` (m) reached at ``t_s``, held ``hold_s`` before the next move."""

    t_s: float
    offsets_enu_m: np.ndarray
    hold_s: float = 0.0


@dataclass(frozen=True)
class Show:
    """A validated show. Construct with :func:`showctl.show.load_show`.

    Attributes
    ----------
    edges0
        ``(E, 2)`` int, 0-based ``(receiver, sender)`` pairs of the communication graph for every
        kind (knn is built from the first keyframe's offsets).
    initial_enu_m
        ``(N, 3)`` start positions, m (z = 0 is the ground for flown shows).
    altitude_m
        Height added to the whole show when flying; ``simulate`` ignores it.
    raw
        The YAML mapping as loaded (for ``sweep --set`` overrides).
    """

    path: str
    name: str
    n: int
    drones: tuple[DroneSpec, ...]
    initial_enu_m: np.ndarray
    duration_s: float
    altitude_m: float
    graph: GraphSpec
    edges0: np.ndarray
    controller: ControllerSpec
    limits: LimitsSpec
    safety: SafetySpec
    origin: GeoOrigin | None
    keyframes: tuple[Keyframe, ...]
    reference: Reference
    lights: Lights | None
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def sysids(self) -> list[int | None]:
        """The fixed MAVLink sysid of each drone (None where the show leaves it to assignment)."""
        return [d.sysid for d in self.drones]

    def summary(self) -> str:
        """One line: name, drones, duration, graph."""
        return f"{self.name}: {self.n} drones, {self.duration_s:g} s, graph {self.graph.kind}"
