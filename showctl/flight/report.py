"""The fly log (named columns) and the fly report (typed), and how both are written.

Log: one row per tick and drone, columns :data:`LOG_COLUMNS` (show frame ENU, m, lifted by
``altitude_m``); ``fly_log.npz`` holds ``data`` (T, N, C) and ``columns`` (C,), ``fly_log.csv`` the
same rows. Columns may be added, never renamed. Report: :class:`FlyReport`, written with
:func:`showctl.outputs.write_json` (non-finite numbers become ``null``). While flying,
:class:`StatusMonitor` turns one tick's arrays into the periodic
:class:`~showctl.flight.events.FlightStatus` (the same tracking error as the report's,
:func:`tracking_errors`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from showctl.events import Event
from showctl.flight.events import FlightStatus
from showctl.flight.outcome import Reason, VehicleOutcome
from showctl.flight.phases import Phase
from showctl.geometry import close_pairs, min_pair_distance
from showctl.outputs import atomic_output, jsonable, write_json

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

LOG_COLUMNS: tuple[str, ...] = (
    "t_s",
    "drone",
    "cmd_vel_e_m_s",
    "cmd_vel_n_m_s",
    "cmd_vel_u_m_s",
    "cmd_acc_e_m_s2",
    "cmd_acc_n_m_s2",
    "cmd_acc_u_m_s2",
    "pos_e_m",
    "pos_n_m",
    "pos_u_m",
    "vel_e_m_s",
    "vel_n_m_s",
    "vel_u_m_s",
    "ref_e_m",
    "ref_n_m",
    "ref_u_m",
    "position_age_s",
    "phase",
    "led_r",
    "led_g",
    "led_b",
    "cmd_pos_e_m",
    "cmd_pos_n_m",
    "cmd_pos_u_m",
)
"""Columns of the fly log, in order. ``cmd_pos_*``: the commanded position of ``--setpoint
full-state`` (the commanded state itself, not the streamed setpoint, which leads it by the
vehicle's lag); empty in the other modes, which command no position."""

MAX_REPORT_EVENTS = 200
"""The report keeps the last this many events."""


@dataclass(frozen=True)
class LogRow:
    """One tick of the log (all ``(N, 3)`` show frame ENU, lifted; ``(N,)`` per drone).

    Attributes
    ----------
    t_s
        Show time, s.
    cmd_vel_m_s, cmd_acc_m_s2
        Commanded velocity (m/s) and acceleration (m/s^2).
    pos_m, vel_m_s
        Measured (stale rows predicted) position (m) and velocity (m/s).
    ref_m
        Reference ``h_i(t)`` lifted, m.
    position_age_s
        Age of each drone's position, s.
    phase
        Each drone's :class:`showctl.flight.phases.Phase` value.
    rgb
        LED colour (0..255), NaN when the show has none.
    cmd_pos_m
        Commanded position (``--setpoint full-state``), m; None (logged NaN) in the other
        modes.
    """

    t_s: float
    cmd_vel_m_s: FloatArray
    cmd_acc_m_s2: FloatArray
    pos_m: FloatArray
    vel_m_s: FloatArray
    ref_m: FloatArray
    position_age_s: FloatArray
    phase: npt.NDArray[np.int64]
    rgb: FloatArray
    cmd_pos_m: FloatArray | None = None


class FlyLog:
    """The rows of one flight, with column access by name."""

    def __init__(self, n: int) -> None:
        self.n = n
        self._rows: list[FloatArray] = []
        self._data: FloatArray | None = None

    def append(self, row: LogRow) -> None:
        """Add one tick."""
        n = self.n
        self._rows.append(
            np.concatenate(
                [
                    np.full((n, 1), row.t_s),
                    np.arange(1, n + 1, dtype=np.float64)[:, None],
                    row.cmd_vel_m_s,
                    row.cmd_acc_m_s2,
                    row.pos_m,
                    row.vel_m_s,
                    row.ref_m,
                    row.position_age_s[:, None],
                    row.phase[:, None].astype(np.float64),
                    row.rgb,
                    np.full((n, 3), np.nan) if row.cmd_pos_m is None else row.cmd_pos_m,
                ],
                axis=1,
            )
        )
        self._data = None

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def data(self) -> FloatArray:
        """``(T, N, C)`` every row so far."""
        if self._data is None:
            self._data = (
                np.stack(self._rows) if self._rows else np.zeros((0, self.n, len(LOG_COLUMNS)))
            )
        return self._data

    def column(self, name: str) -> FloatArray:
        """``(T, N)`` one column by name."""
        return self.data[:, :, LOG_COLUMNS.index(name)]

    def columns(self, *names: str) -> FloatArray:
        """``(T, N, len(names))`` several columns by name."""
        idx = [LOG_COLUMNS.index(c) for c in names]
        return self.data[:, :, idx]

    def write(self, folder: Path) -> None:
        """``fly_log.npz`` and ``fly_log.csv`` in ``folder`` (created), atomically."""
        if not self._rows:
            return
        folder.mkdir(parents=True, exist_ok=True)
        data = self.data
        with atomic_output(folder / "fly_log.npz", "wb") as fb:
            np.savez_compressed(fb, data=data, columns=np.array(LOG_COLUMNS))
        with atomic_output(folder / "fly_log.csv", "w") as f:
            w = csv.writer(f)
            w.writerow(LOG_COLUMNS)
            for r in data.reshape(-1, data.shape[2]):
                w.writerow([f"{x:.4f}" if np.isfinite(x) else "" for x in r])


@dataclass(frozen=True)
class VehicleRow:
    """One show drone's vehicle in the report."""

    drone: int
    network: int
    sysid: int
    autopilot: str
    phase: str


@dataclass(frozen=True)
class LoopFigures:
    """Loop timing over the show, ms (NaN when no tick ran)."""

    loop_period_p50_ms: float
    loop_period_p99_ms: float
    loop_period_max_ms: float
    loop_work_p50_ms: float
    loop_work_p99_ms: float

    @classmethod
    def of(cls, periods_s: Sequence[float], work_s: Sequence[float]) -> LoopFigures:
        """Percentiles of the measured periods and work per tick (s in, ms out; NaN when
        there are none)."""
        per = np.array(periods_s, dtype=np.float64) * 1e3
        work = np.array(work_s, dtype=np.float64) * 1e3

        def pct(x: FloatArray, q: float) -> float:
            return float(np.percentile(x, q)) if len(x) else math.nan

        return cls(
            loop_period_p50_ms=pct(per, 50),
            loop_period_p99_ms=pct(per, 99),
            loop_period_max_ms=pct(per, 100),
            loop_work_p50_ms=pct(work, 50),
            loop_work_p99_ms=pct(work, 99),
        )


@dataclass(frozen=True)
class TrackFigures:
    """What the telemetry says of the flown show (show frame, m).

    Attributes
    ----------
    per_vehicle_max_error_m
        Each drone's largest tracking error while fresh (None: never fresh).
    final_formation_error_m
        Largest pairwise difference of the deviations at the last tick over the drones that
        flew the whole show (None with fewer than two).
    min_inter_drone_distance_m
        Smallest distance between two fresh drones at any tick (None: never two).
    collisions
        Distinct pairs of fresh drones that came closer than rho_min.
    steps
        Ticks logged.
    dt_s
        Loop period, s.
    max_command_error_m
        Largest distance of a fresh drone from its commanded position (``--setpoint
        full-state``: how well the vehicle itself follows the commanded state; None in the
        other modes). The tracking errors above are measured against the reference.
    """

    per_vehicle_max_error_m: tuple[float | None, ...]
    final_formation_error_m: float | None
    min_inter_drone_distance_m: float | None
    collisions: int
    steps: int
    dt_s: float
    max_command_error_m: float | None = None


def tracking_errors(
    pos_m: FloatArray, ref_m: FloatArray, fresh: BoolArray, *, anchored: bool
) -> FloatArray:
    """Distance of each drone from its reference, m, ``(..., N)`` from ``(..., N, 3)``; NaN where
    not ``fresh``. Not anchored (consensus only): relative to the formation's mean deviation over
    the fresh drones."""
    err = pos_m - ref_m
    if not anchored:
        with np.errstate(all="ignore"):
            err = err - np.nanmean(np.where(fresh[..., None], err, np.nan), axis=-2, keepdims=True)
    return np.where(fresh, np.linalg.norm(err, axis=-1), np.nan)


_FLYING = np.array(
    [
        int(p)
        for p in (
            Phase.TAKEOFF, Phase.CLIMB, Phase.READY, Phase.SHOW, Phase.LANDING, Phase.MODE_LOST
        )
    ]
)
"""Phases whose vehicles count in the live distances (in the air or coming down)."""


class StatusMonitor:
    """Builds the periodic :class:`~showctl.flight.events.FlightStatus` from one tick's arrays
    and keeps the worst figures of the flight so far (pure: no I/O, no clock).

    Parameters
    ----------
    threshold_m
        ``safety.min_distance_m``.
    duration_s
        The show's duration, s.
    stale_s
        A position older than this is stale (left out of the distances and errors), s.
    anchored
        Tracking errors against the absolute reference (else relative to the formation's mean).
    """

    def __init__(
        self, *, threshold_m: float, duration_s: float, stale_s: float, anchored: bool
    ) -> None:
        self.threshold_m = threshold_m
        self.duration_s = duration_s
        self.stale_s = stale_s
        self.anchored = anchored
        self.worst_distance: tuple[float, float, tuple[int, int]] | None = None
        self.worst_error_m: float | None = None
        self._periods: tuple[int, int] = (0, 0)

    def update(
        self,
        *,
        stage: str,
        t_s: float,
        phase: npt.NDArray[np.int64],
        pos_m: FloatArray,
        ref_m: FloatArray | None,
        age_s: FloatArray,
        battery_pct: FloatArray,
        periods_s: list[float],
        messages_lost: int,
        messages_received: int,
        rgb: FloatArray | None,
    ) -> FlightStatus:
        """The status now. ``phase`` holds :class:`showctl.flight.phases.Phase` values; ``ref_m``
        the lifted reference (None before the show); ``battery_pct`` NaN where unknown;
        ``periods_s`` the running loop clock's measured periods (read since the last call)."""
        fresh = (age_s <= self.stale_s) & np.isfinite(pos_m).all(axis=1)
        airborne = np.isin(phase, _FLYING) & fresh
        now = min_pair_distance(pos_m, airborne)
        worst = self.worst_distance
        if now is not None and (worst is None or now.distance_m < worst[0]):
            when = t_s if stage == "show" else math.nan  # no show time before the show
            self.worst_distance = (now.distance_m, when, (now.i + 1, now.j + 1))
        err_now: float | None = None
        if ref_m is not None:
            in_show = (phase == int(Phase.SHOW)) & fresh
            if in_show.any():
                err_now = float(np.nanmax(tracking_errors(pos_m, ref_m, in_show,
                                                          anchored=self.anchored)))
                if self.worst_error_m is None or err_now > self.worst_error_m:
                    self.worst_error_m = err_now
        known = np.isfinite(battery_pct)
        low = int(np.argmin(np.where(known, battery_pct, np.inf))) if known.any() else None
        key, seen = self._periods
        if key != id(periods_s) or seen > len(periods_s):
            seen = 0
        recent = np.asarray(periods_s[seen:], dtype=np.float64) * 1e3
        self._periods = (id(periods_s), len(periods_s))
        counts = np.bincount(phase, minlength=len(Phase))
        worst = self.worst_distance
        return FlightStatus(
            stage=stage,
            t_s=float(t_s),
            duration_s=self.duration_s,
            phases=tuple((p.name.lower(), int(counts[p])) for p in Phase if counts[p]),
            min_distance_m=None if now is None else now.distance_m,
            min_pair=None if now is None else (now.i + 1, now.j + 1),
            worst_min_distance_m=None if worst is None else worst[0],
            worst_min_distance_t_s=None if worst is None or math.isnan(worst[1]) else worst[1],
            worst_pair=None if worst is None else worst[2],
            threshold_m=self.threshold_m,
            tracking_error_m=err_now,
            worst_tracking_error_m=self.worst_error_m,
            stale=int(((age_s > self.stale_s) & (phase != int(Phase.LOST))).sum()),
            lost=int((phase == int(Phase.LOST)).sum()),
            battery_pct=None if low is None else float(battery_pct[low]),
            battery_drone=None if low is None else low + 1,
            loop_period_ms=float(recent.mean()) if len(recent) else None,
            loop_period_max_ms=float(recent.max()) if len(recent) else None,
            messages_lost=int(messages_lost),
            messages_received=int(messages_received),
            pos_enu_m=tuple(map(tuple, pos_m.tolist())),
            rgb=None if rgb is None else tuple(map(tuple, np.nan_to_num(rgb).astype(int).tolist())),
        )


def positions_at_rows(log: FlyLog, stale_s: float) -> FloatArray:
    """``(T, N, 3)`` each logged position predicted to its row's time, show frame ENU, m.

    Constant velocity over ``position_age_s``: a fresh sample (age at most ``stale_s``) is logged
    as received, a stale one already predicted by its age beyond ``stale_s`` (fly's backend), so
    each is carried forward by ``min(age, stale_s)``. Under loss two drones' latest samples are
    of different instants; a raw pair of them reads a pass that never happened (0.93 m against a
    true 1.17 m at 20 % loss), so the pair figures (closest pass, pairs below rho_min) compare the
    drones at the same instant.
    """
    pos = log.columns("pos_e_m", "pos_n_m", "pos_u_m")
    vel = log.columns("vel_e_m_s", "vel_n_m_s", "vel_u_m_s")
    age = log.column("position_age_s")
    with np.errstate(invalid="ignore"):
        dt = np.minimum(np.where(np.isfinite(age), age, 0.0), stale_s)[:, :, None]
        out: FloatArray = np.where(np.isfinite(vel), pos + vel * dt, pos)
    return out


def track_figures(
    log: FlyLog,
    *,
    stale_s: float,
    rho_min_m: float,
    anchored: bool,
    finished: BoolArray,
    dt_s: float,
) -> TrackFigures:
    """:class:`TrackFigures` from the log (``finished``: drones that flew the whole show)."""
    pos = log.columns("pos_e_m", "pos_n_m", "pos_u_m")
    ref = log.columns("ref_e_m", "ref_n_m", "ref_u_m")
    fresh = log.column("position_age_s") <= stale_s
    e = tracking_errors(pos, ref, fresh, anchored=anchored)
    now = positions_at_rows(log, stale_s)
    with np.errstate(all="ignore"):
        per = [None if not np.isfinite(x) else float(x) for x in np.nanmax(e, axis=0)]
    dev = pos[-1] - ref[-1]
    ok = np.isfinite(dev).all(axis=1) & finished
    final = None
    if ok.sum() >= 2:
        dd = dev[ok]
        final = float(np.max(np.linalg.norm(dd[:, None] - dd[None, :], axis=2)))
    best: float | None = None
    pairs: set[tuple[int, int]] = set()
    for k in range(pos.shape[0]):
        closest = min_pair_distance(now[k], fresh[k])
        if closest is not None and (best is None or closest.distance_m < best):
            best = closest.distance_m
        for a, b in close_pairs(now[k], rho_min_m, fresh[k]).tolist():
            pairs.add((a, b))
    cmd = log.columns("cmd_pos_e_m", "cmd_pos_n_m", "cmd_pos_u_m")
    gap = np.linalg.norm(pos - cmd, axis=2)
    gap = gap[fresh & np.isfinite(gap)]
    worst = float(gap.max()) if gap.size else None
    return TrackFigures(tuple(per), final, best, len(pairs), int(pos.shape[0]), dt_s, worst)


@dataclass(frozen=True)
class Predicted:
    """What ``simulate`` predicts for the flown show: the same show, limits, anchoring and loop
    period, from the positions fly holds before the show (show frame, m; None: undefined).

    Attributes
    ----------
    max_tracking_error_m, final_formation_error_m, time_to_formation_s, mean_control_effort
        The metrics contract's figures of the simulated flight (m, m, s, m/s^2).
    """

    max_tracking_error_m: float | None
    final_formation_error_m: float | None
    time_to_formation_s: float | None
    mean_control_effort: float | None


def predicted_figures(show: Any, *, anchored: bool, dt_s: float) -> Predicted | None:
    """:class:`Predicted` for ``show`` (a ``showctl.show.Show``); None when it cannot be
    simulated (e.g. gains that do not stabilise it)."""
    from dataclasses import replace

    from showctl.errors import ShowctlError
    from showctl.sim import simulate

    start = np.array(show.initial_enu_m, dtype=np.float64)
    start[:, 2] = np.asarray(show.reference.h(0.0), dtype=np.float64)[:, 2]  # fly holds there
    try:
        m = simulate(replace(show, initial_enu_m=start), dt_s=dt_s, anchoring=anchored).metrics
    except (ShowctlError, ValueError):
        return None
    return Predicted(m.max_tracking_error_m, m.final_formation_error_m, m.time_to_formation_s,
                     m.mean_control_effort)


@dataclass
class FlyReport:
    """What happened (``as_dict()`` is the ``--json`` document; keys as documented).

    Attributes
    ----------
    outcome
        ``completed``, ``degraded``, ``aborted`` or ``refused``
        (:class:`showctl.flight.outcome.Outcome`, judged by :func:`~showctl.flight.outcome.judge`).
    vehicle_outcomes, reasons
        One :class:`~showctl.flight.outcome.VehicleOutcome` row per drone, and every
        :class:`~showctl.flight.outcome.Reason` the flight was not ``completed``.
    ignored_checks
        Preflight check ids the operator chose to fly past (``--ignore-check``).
    thresholds
        The distances the outcome is measured against (``safety_thresholds``), JSON-ready.
    show, drones
        The show's name and drone count.
    events
        The flight's events, last :data:`MAX_REPORT_EVENTS`.
    vehicles
        One row per drone (empty when refused before the assignment).
    loop, track
        Loop timing and the flown figures (None when refused before flying).
    metrics
        The metrics contract over the drones that flew the whole show (None with fewer than
        two); ``metrics_drones`` lists them (1-based).
    setpoint
        The ``--setpoint`` mode flown ("" when refused before the show).
    predicted
        What ``simulate`` predicts for the same show and limits (:class:`Predicted`), beside
        the flown ``max_tracking_error_m`` and ``final_formation_error_m``.
    """

    outcome: str
    show: str
    drones: int
    events: list[Event] = field(default_factory=list)
    vehicles: list[VehicleRow] = field(default_factory=list)
    loop: LoopFigures | None = None
    max_position_age_s: float = 0.0
    rate_hz: float = 0.0
    anchored: bool = True
    messages_received: int = 0
    messages_lost: int = 0
    messages_sent: int = 0
    track: TrackFigures | None = None
    metrics: Mapping[str, Any] | None = None
    metrics_drones: list[int] = field(default_factory=list)
    refused: bool = False
    vehicle_outcomes: list[VehicleOutcome] = field(default_factory=list)
    reasons: list[Reason] = field(default_factory=list)
    ignored_checks: list[str] = field(default_factory=list)
    thresholds: Mapping[str, Any] | None = None
    setpoint: str = ""
    predicted: Predicted | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    """More keys of the flight (the preflight gate's figures, the failsafe parameters)."""

    @property
    def min_inter_drone_distance_m(self) -> float | None:
        """Every fresh vehicle's closest pass (a lost or geofenced one included); the metrics
        contract's (finishers only, between samples) may only tighten it."""
        values = [
            x
            for x in (
                None if self.track is None else self.track.min_inter_drone_distance_m,
                None if self.metrics is None else self.metrics.get("min_inter_drone_distance_m"),
            )
            if x is not None
        ]
        return min(values) if values else None

    @property
    def collisions(self) -> int:
        """The larger of the fresh-vehicle count and the metrics contract's."""
        a = 0 if self.track is None else self.track.collisions
        b = 0 if self.metrics is None else int(self.metrics.get("collisions") or 0)
        return max(a, b)

    @property
    def final_formation_error_m(self) -> float | None:
        if self.metrics is not None and "final_formation_error_m" in self.metrics:
            v = self.metrics["final_formation_error_m"]
            return None if v is None else float(v)
        return None if self.track is None else self.track.final_formation_error_m

    def as_dict(self) -> dict[str, Any]:
        """The JSON document (flat keys, as ``showctl fly --json`` has always written)."""
        out: dict[str, Any] = {"outcome": self.outcome, "show": self.show, "drones": self.drones}
        out["reasons"] = [vars(r).copy() for r in self.reasons]
        out["ignored_checks"] = list(self.ignored_checks)
        out.update(self.extra)
        if self.refused:
            out["events"] = [e.as_dict() for e in self.events[-MAX_REPORT_EVENTS:]]
            return out
        out["vehicle_outcomes"] = [jsonable(vars(v).copy()) for v in self.vehicle_outcomes]
        if self.thresholds is not None:
            out["thresholds"] = dict(self.thresholds)
        out["vehicles"] = [vars(v).copy() for v in self.vehicles]
        if self.loop is not None:
            out.update(vars(self.loop))
        out["max_position_age_s"] = self.max_position_age_s
        out["rate_hz"] = self.rate_hz
        out["anchored"] = self.anchored
        out["messages_received"] = self.messages_received
        out["messages_lost"] = self.messages_lost
        out["messages_sent"] = self.messages_sent
        out["events"] = [e.as_dict() for e in self.events[-MAX_REPORT_EVENTS:]]
        if self.track is not None:
            t = self.track
            out["per_vehicle_max_error_m"] = list(t.per_vehicle_max_error_m)
            out["final_formation_error_m"] = t.final_formation_error_m
            out["min_inter_drone_distance_m"] = t.min_inter_drone_distance_m
            out["collisions"] = t.collisions
            out["steps"] = t.steps
            out["dt_s"] = t.dt_s
            out["max_command_error_m"] = t.max_command_error_m
            # what the tracking figures measure: the measured position against the reference
            out["tracking_error_of"] = (
                "measured position - reference" if self.anchored
                else "measured position - reference - mean deviation")
        if self.metrics is not None:
            out["metrics_drones"] = list(self.metrics_drones)
            for k, v in dict(self.metrics).items():
                if k not in ("steps", "dt_s", "drones"):
                    out[k] = v
        if self.track is not None:
            out["min_inter_drone_distance_m"] = self.min_inter_drone_distance_m
            out["collisions"] = self.collisions
        if self.setpoint:
            out["setpoint"] = self.setpoint
        if self.predicted is not None:
            out["predicted"] = vars(self.predicted).copy()
        return out

    def get(self, key: str, default: Any = None) -> Any:
        """One key of :meth:`as_dict` (JSON-ready)."""
        return jsonable(self.as_dict().get(key, default))

    def write_json(self, path: Path) -> None:
        """Write :meth:`as_dict` to ``path`` (folder created) through ``outputs.write_json``."""
        path.parent.mkdir(parents=True, exist_ok=True)
        write_json(path, self.as_dict())
