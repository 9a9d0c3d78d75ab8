"""The verdict of a flight: one :class:`Outcome`, per-vehicle rows and the reasons, judged purely.

:func:`judge` takes what the sequence knows of each vehicle (:class:`VehicleFacts`) and the
fleet-wide facts (refused, aborted by the operator, cut short by a failure, land-all geofence) and
the distance thresholds of :func:`showctl.control.safety.safety_thresholds`; nothing here touches
a socket or a clock.

Rules
-----
* ``refused``: nothing was armed (a check, discovery, the confirmation). Exit 1.
* ``aborted``: the show was cut short (the operator's Ctrl-C / SIGTERM: exit 130; a flight failure
  or a land-all geofence breach: exit 1).
* ``completed``: every vehicle flew the whole show, landed and disarmed, was never stale for more
  than :data:`STALE_LIMIT_S`, never breached the geofence, and no pair of fresh vehicles came
  below ``safety.min_distance_m``. Exit 0.
* ``degraded``: the show ran to its end but one of those did not hold; each failure is a
  :class:`Reason` (kind, drone, sysid, detail). Exit 1. Besides those: a vehicle whose link
  failed during the flight (``link_failed``: a TCP connection closed, even if it reconnected at
  once; not counted again for a vehicle that was ``lost``), and a vehicle that left the show's
  mode mid-show (``mode_lost``: PX4 out of OFFBOARD, ArduCopter out of GUIDED, e.g. an RC or
  ground-station override or its own failsafe; the mode it went to and the show time are named).

A vehicle whose position was older than :data:`STALE_LIMIT_S` flew that long on predictions: the
barrier's bound for a stale vehicle (``keep_m - a_max (s + t)^2 / 2``) has lost 2 m at 4 m/s^2
after 1 s, so a longer gap is no longer a flight the ground station controlled.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from showctl.control.safety import SafetyThresholds
from showctl.geometry import close_pairs

STALE_LIMIT_S = 1.0
"""A vehicle whose position was older than this during the show makes the flight degraded, s
(twice fly's ``stale_s``, 20 loop periods at 20 Hz; at 20 % packet loss a gap this long has
probability 0.2^20)."""


class Outcome(str, enum.Enum):
    """The report's ``outcome`` value."""

    COMPLETED = "completed"
    DEGRADED = "degraded"
    ABORTED = "aborted"
    REFUSED = "refused"


ReasonKind = Literal[
    "refused",
    "aborted",
    "failed",
    "lost",
    "stale",
    "not_finished",
    "failed_to_land",
    "below_min_distance",
    "collision",
    "geofence",
    "link_failed",
    "mode_lost",
]
"""Why a flight was not ``completed`` (``collision``: below ``rho_min``)."""


@dataclass(frozen=True)
class Reason:
    """One reason of a verdict: ``drone`` 1-based and ``sysid`` (None for fleet-wide ones)."""

    kind: ReasonKind
    drone: int | None
    sysid: int | None
    detail: str


@dataclass(frozen=True)
class VehicleFacts:
    """What the sequence knows of one show drone's vehicle after the flight.

    Attributes
    ----------
    drone, network, sysid
        Show drone (1-based) and its vehicle.
    finished
        Flew the whole show (in the show phase when the show clock ended).
    lost
        No position for fly's ``lost_s`` at some point.
    disarmed
        Seen disarmed at the end (a lost vehicle is never seen so).
    geofence
        Breached the geofence.
    max_position_age_s
        Oldest position the loop flew this vehicle on during the show, s.
    closest_m
        Its closest pass to any other fresh vehicle during the show, m (inf: none).
    closest_to
        The drone (1-based) of that pass (None: none).
    messages_lost
        Messages from this vehicle lost on the way (sequence gaps).
    link_failures
        Times its link failed (a TCP connection closed) between arming and the end of the flight.
    link_down_s
        Total time without a link over those failures, s on the flight's clock (None: unknown).
    mode_lost_to
        The mode it went to when it left the show's mode mid-show (the autopilot's name for it,
        e.g. ``POSCTL``, ``LAND``); None: it never did.
    mode_lost_t_s
        Show time when that was first seen, s.
    """

    drone: int
    network: int
    sysid: int
    finished: bool
    lost: bool
    disarmed: bool
    geofence: bool = False
    max_position_age_s: float = 0.0
    closest_m: float = math.inf
    closest_to: int | None = None
    messages_lost: int = 0
    link_failures: int = 0
    link_down_s: float | None = None
    mode_lost_to: str | None = None
    mode_lost_t_s: float | None = None


@dataclass(frozen=True)
class VehicleOutcome:
    """One row of the report's ``vehicle_outcomes``."""

    drone: int
    network: int
    sysid: int
    outcome: Literal["completed", "degraded"]
    reasons: tuple[ReasonKind, ...]
    finished: bool
    landed: bool
    max_position_age_s: float | None
    closest_m: float | None
    messages_lost: int
    link_failures: int = 0
    link_down_s: float | None = None
    mode_lost_to: str | None = None
    mode_lost_t_s: float | None = None


@dataclass(frozen=True)
class Verdict:
    """The judged flight: outcome, per-vehicle rows, reasons and the exit code."""

    outcome: Outcome
    vehicles: tuple[VehicleOutcome, ...] = ()
    reasons: tuple[Reason, ...] = ()
    exit_code: int = 0
    thresholds: SafetyThresholds | None = None
    stale_limit_s: float = STALE_LIMIT_S

    def summary(self) -> str:
        """One line: ``degraded: sysid 3 lost; ...`` (the first 10 reasons)."""
        parts = [r.detail for r in self.reasons[:10]]
        more = len(self.reasons) - 10
        if more > 0:
            parts.append(f"and {more} more")
        return self.outcome.value + (": " + "; ".join(parts) if parts else "")


@dataclass(frozen=True)
class FleetFacts:
    """Fleet-wide facts of a flight."""

    refused: str | None = None
    """Why nothing was armed (None: armed)."""
    operator_abort: bool = False
    failure: str | None = None
    """The error that cut the flight short (None: none)."""
    geofence_land_all: bool = False
    extra: tuple[Reason, ...] = field(default_factory=tuple)


def _who(v: VehicleFacts) -> str:
    net = f"net {v.network} " if v.network else ""
    return f"drone {v.drone} ({net}sysid {v.sysid})"


def _link_words(who: str, v: VehicleFacts) -> str:
    times = "once" if v.link_failures == 1 else f"{v.link_failures} times"
    down = "" if v.link_down_s is None else f", {v.link_down_s:.2f} s without link in all"
    return f"{who} link failed {times}{down}"


def judge(
    vehicles: Sequence[VehicleFacts],
    fleet: FleetFacts,
    thresholds: SafetyThresholds,
    *,
    stale_limit_s: float = STALE_LIMIT_S,
) -> Verdict:
    """The :class:`Verdict` of a flight (see the module docstring for the rules)."""
    if fleet.refused is not None:
        return Verdict(
            Outcome.REFUSED,
            reasons=(Reason("refused", None, None, fleet.refused),),
            exit_code=1,
            thresholds=thresholds,
            stale_limit_s=stale_limit_s,
        )
    reasons: list[Reason] = []
    rows: list[VehicleOutcome] = []
    for v in vehicles:
        mine: list[Reason] = []
        who = _who(v)
        if v.lost:
            mine.append(Reason("lost", v.drone, v.sysid, f"{who} lost"))
        elif v.max_position_age_s > stale_limit_s:
            mine.append(
                Reason(
                    "stale",
                    v.drone,
                    v.sysid,
                    f"{who} stale for {v.max_position_age_s:.3g} s (limit {stale_limit_s:g} s)",
                )
            )
        if v.link_failures > 0 and not v.lost:
            mine.append(Reason("link_failed", v.drone, v.sysid, _link_words(who, v)))
        if v.mode_lost_to is not None and not v.lost:
            at = "" if v.mode_lost_t_s is None else f" at show time {v.mode_lost_t_s:.1f} s"
            mine.append(
                Reason(
                    "mode_lost",
                    v.drone,
                    v.sysid,
                    f"{who} left the show's mode for {v.mode_lost_to}{at}",
                )
            )
        if v.geofence:
            mine.append(Reason("geofence", v.drone, v.sysid, f"{who} breached the geofence"))
        left = v.lost or v.geofence or v.mode_lost_to is not None
        if not v.finished and not left:
            mine.append(Reason("not_finished", v.drone, v.sysid, f"{who} did not fly the show"))
        if not v.disarmed:
            what = "not seen landed and disarmed" if v.lost else "failed to land and disarm"
            mine.append(Reason("failed_to_land", v.drone, v.sysid, f"{who} {what}"))
        kind = thresholds.classify(v.closest_m) if math.isfinite(v.closest_m) else "ok"
        if kind != "ok":
            label = (
                thresholds.rho_min_label()
                if kind == "collision"
                else thresholds.min_distance_label()
            )
            mine.append(
                Reason(
                    kind,
                    v.drone,
                    v.sysid,
                    f"{who} came within {v.closest_m:.3g} m of drone {v.closest_to} "
                    f"(below {label})",
                )
            )
        rows.append(
            VehicleOutcome(
                drone=v.drone,
                network=v.network,
                sysid=v.sysid,
                outcome="degraded" if mine else "completed",
                reasons=tuple(r.kind for r in mine),
                finished=v.finished,
                landed=v.disarmed,
                max_position_age_s=(
                    v.max_position_age_s if math.isfinite(v.max_position_age_s) else None
                ),
                closest_m=v.closest_m if math.isfinite(v.closest_m) else None,
                messages_lost=int(v.messages_lost),
                link_failures=int(v.link_failures),
                link_down_s=v.link_down_s,
                mode_lost_to=v.mode_lost_to,
                mode_lost_t_s=v.mode_lost_t_s,
            )
        )
        reasons += mine
    reasons += list(fleet.extra)
    if fleet.operator_abort or fleet.failure is not None or fleet.geofence_land_all:
        head: list[Reason] = []
        if fleet.operator_abort:
            head.append(Reason("aborted", None, None, "aborted by the operator"))
        if fleet.failure is not None:
            head.append(Reason("failed", None, None, f"failed: {fleet.failure}"))
        if fleet.geofence_land_all:
            head.append(Reason("geofence", None, None, "geofence breach: all landed"))
        return Verdict(
            Outcome.ABORTED,
            tuple(rows),
            tuple(head + reasons),
            130 if fleet.operator_abort else 1,
            thresholds,
            stale_limit_s,
        )
    if reasons:
        return Verdict(
            Outcome.DEGRADED, tuple(rows), tuple(reasons), 1, thresholds, stale_limit_s
        )
    return Verdict(Outcome.COMPLETED, tuple(rows), (), 0, thresholds, stale_limit_s)


FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


def closest_passes(
    pos_m: FloatArray, fresh: BoolArray, radius_m: float
) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """Each drone's closest pass to another fresh drone, over the ticks of a log.

    ``pos_m`` ``(T, N, 3)`` (any common frame, m), ``fresh`` ``(T, N)``; only passes closer than
    ``radius_m`` are searched (KD-tree pairs, no N x N arrays). Returns ``(N,)`` distances (inf
    where none came within ``radius_m``) and ``(N,)`` 0-based partners (-1: none).
    """
    t_n = pos_m.shape[1] if pos_m.ndim == 3 else 0
    best = np.full(t_n, np.inf)
    other = np.full(t_n, -1, dtype=np.int64)
    for k in range(pos_m.shape[0]):
        p = pos_m[k]
        mask = fresh[k] & np.isfinite(p).all(axis=1)
        pairs = close_pairs(p, radius_m, mask)
        if len(pairs) == 0:
            continue
        d = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
        for (i, j), dist in zip(pairs.tolist(), d.tolist(), strict=True):
            if dist < best[i]:
                best[i], other[i] = dist, j
            if dist < best[j]:
                best[j], other[j] = dist, i
    return best, other


class LinkDowntime:
    """Per drone: link failures since :meth:`start` and the total time without a link.

    Fed by the sequence with the fleet's counters and link states (times on the flight's clock,
    s); holds no clock or socket itself.
    """

    def __init__(self, n: int) -> None:
        self.base = np.zeros(n, dtype=np.int64)
        self.down_since = np.full(n, np.nan)
        self.down_s = np.zeros(n)

    def start(self, failures: Sequence[int]) -> None:
        """The flight begins: failures counted so far (before arming) are not the flight's."""
        self.base = np.asarray(failures, dtype=np.int64).copy()
        self.down_since[:] = np.nan
        self.down_s[:] = 0.0

    def update(self, now_s: float, up: Sequence[bool]) -> None:
        """The links' states at ``now_s``: a drone going down starts a gap, coming up ends it."""
        u = np.asarray(up, dtype=bool)
        going_down = ~u & np.isnan(self.down_since)
        coming_up = u & ~np.isnan(self.down_since)
        self.down_s[coming_up] += now_s - self.down_since[coming_up]
        self.down_since[coming_up] = np.nan
        self.down_since[going_down] = now_s

    def failures(self, failures: Sequence[int]) -> npt.NDArray[np.int64]:
        """``(N,)`` failures since :meth:`start` from the fleet's counters now."""
        out: npt.NDArray[np.int64] = np.maximum(np.asarray(failures, dtype=np.int64) - self.base, 0)
        return out

    def total_s(self, now_s: float) -> FloatArray:
        """``(N,)`` total time without a link up to ``now_s`` (a gap still open counts), s."""
        open_ = ~np.isnan(self.down_since)
        out: FloatArray = self.down_s.copy()
        out[open_] += now_s - self.down_since[open_]
        return out
