"""Findings and reports of the preflight checks: data objects, their text rendering and JSON.

A :class:`Finding` is one failed check: which check, which drones (1-based), when (show time, s),
the measured value and the limit it broke, and a sentence. A :class:`PreflightReport` holds the
findings of a run together with the checks that were run and the figures they measured, so a
passing report still says *how* safe the show is (closest approach, peak speeds, ...).

Rendering: :func:`check_lines` gives one :class:`CheckLine` per check (its worst case against its
limit and the margin left, also on a pass), failed checks first and worst first;
:func:`format_report` writes them and then the findings grouped by check, worst first
(:func:`format_table`). Monte Carlo trials are numbered from 0 everywhere.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from showctl.outputs import jsonable, write_json

CheckId = Literal[
    # plan (showctl.preflight.plan)
    "graph", "gains", "avoidance", "takeoff", "battery", "continuity", "landing",
    # reference trajectories (showctl.preflight.static)
    "min_distance", "horizontal_speed", "vertical_speed", "acceleration", "horizontal_accel",
    "vertical_accel", "altitude", "ground", "min_nav_altitude", "geofence", "avoidance_room",
    "closing_speed",
    # the simulated closed loop (showctl.preflight.closed_loop), nominal and Monte Carlo
    "sim_collision", "sim_min_distance", "sim_speed", "sim_accel", "sim_closing_speed",
    "mc_collision", "mc_min_distance", "mc_speed", "mc_accel", "mc_closing_speed",
    # live vehicles (showctl.preflight.live)
    "vehicle_missing", "heartbeat", "position", "gps_fix", "battery_level", "armed", "landed",
    "slot", "autopilot",
    # the vehicles' own link-loss failsafe (showctl.preflight.live): the forecast of a total
    # loss of the ground station, and (live) each vehicle's failsafe parameters
    "link_loss", "failsafe",
]
"""Every preflight check's id: findings are told apart by it, never by their message."""

CHECK_IDS: frozenset[str] = frozenset(get_args(CheckId))


@dataclass(frozen=True)
class Finding:
    """One failed check.

    Attributes
    ----------
    check
        The check's id (:data:`CheckId`, e.g. ``"min_distance"``, ``"horizontal_speed"``,
        ``"battery"``); an unknown id raises ``ValueError``.
    drones
        1-based numbers of the drones concerned (empty when the finding is about the show).
    t_s
        Show time of the worst case, s (``None`` when not a moment in the show).
    value
        The measured value, in the check's unit (``unit``).
    limit
        The limit the value broke, same unit.
    message
        One sentence for the operator.
    unit
        Unit of ``value`` and ``limit`` (``"m"``, ``"m/s"``, ...).
    trial
        The Monte Carlo trial (0-based, replayable with ``default_rng([seed, trial])``) of an
        ``mc_*`` finding; None otherwise.
    """

    check: CheckId
    drones: tuple[int, ...]
    t_s: float | None
    value: float | None
    limit: float | None
    message: str
    unit: str = ""
    trial: int | None = None

    def __post_init__(self) -> None:
        if self.check not in CHECK_IDS:
            raise ValueError(f"unknown preflight check id {self.check!r}")

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (:func:`showctl.outputs.jsonable`: non-finite floats are ``null``)."""
        out: dict[str, Any] = jsonable(
            {
                "check": self.check,
                "drones": list(self.drones),
                "t_s": self.t_s,
                "value": self.value,
                "limit": self.limit,
                "unit": self.unit,
                "message": self.message,
            }
            | ({} if self.trial is None else {"trial": self.trial})
        )
        return out


@dataclass
class PreflightReport:
    """The outcome of a set of preflight checks.

    Attributes
    ----------
    findings
        Every failed check (empty when the show passed).
    checks
        Names of the checks that were run (a check that ran and is absent from ``findings``
        passed).
    figures
        Measured figures, SI units in the key names (``min_distance_m``,
        ``max_horizontal_speed_m_s``, ...), for the operator and the JSON.
    show
        Name of the show file checked.
    """

    findings: list[Finding] = field(default_factory=list)
    checks: list[CheckId] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)
    show: str = ""

    @property
    def passed(self) -> bool:
        """True when no check failed."""
        return not self.findings

    def failed_checks(self) -> list[CheckId]:
        """Names of the checks with at least one finding, in the order they were run."""
        bad = {f.check for f in self.findings}
        order = [c for c in self.checks if c in bad]
        return order + sorted(bad - set(order))

    def extend(self, other: PreflightReport) -> None:
        """Append another report's findings, checks and figures to this one."""
        self.findings.extend(other.findings)
        self.checks.extend(c for c in other.checks if c not in self.checks)
        self.figures.update(other.figures)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict: ``passed``, ``show``, ``checks``, ``failed``, ``findings``,
        ``figures``."""
        return {
            "show": self.show,
            "passed": self.passed,
            "checks": list(self.checks),
            "failed": self.failed_checks(),
            "findings": [f.as_dict() for f in self.findings],
            "figures": jsonable(self.figures),
        }


def _drones(d: tuple[int, ...], most: int = 6) -> str:
    if not d:
        return "-"
    shown = ", ".join(str(i) for i in d[:most])
    return shown + (f" +{len(d) - most}" if len(d) > most else "")


def format_table(findings: list[Finding], max_rows: int = 40) -> str:
    """The findings as a plain-text table (at most ``max_rows`` rows, then a count); numbers by
    :func:`format_number`, times by :func:`format_time`, a ``trial`` column (0-based) when a
    row has one."""
    trials = any(f.trial is not None for f in findings[:max_rows])
    head = ("check", "drones", "t (s)", *(("trial",) if trials else ()), "value", "limit",
            "message")

    def unit(x: float | None, f: Finding) -> str:
        return format_number(x) + (f" {f.unit}" if f.unit and x is not None else "")

    rows = [
        (
            f.check,
            _drones(f.drones),
            format_time(f.t_s),
            *((("-" if f.trial is None else str(f.trial)),) if trials else ()),
            unit(f.value, f),
            unit(f.limit, f),
            f.message,
        )
        for f in findings[:max_rows]
    ]
    cols = len(head) - 1
    widths = [max(len(r[c]) for r in [head, *rows]) for c in range(cols)]
    lines = []
    for r in [head, *rows]:
        cells = [r[c].ljust(widths[c]) for c in range(cols)]
        lines.append("  ".join(cells) + "  " + r[cols])
    lines.insert(1, "  ".join("-" * w for w in widths) + "  " + "-" * 7)
    if len(findings) > max_rows:
        lines.append(f"... and {len(findings) - max_rows} more findings (all in --json)")
    return "\n".join(lines)

# --- rendering ------------------------------------------------------------------------------------
# One summary line per check (margins even on a pass), findings grouped by check, worst first.
# Numbers are written by :func:`format_number` everywhere (header, summary and rows), so the same
# quantity always reads the same.


def format_number(x: float | None, digits: int = 3) -> str:
    """``x`` to ``digits`` significant figures, trailing zeros dropped (``3.18``, ``0.3``,
    ``8.6e-06``, ``1250``); ``-`` for None."""
    if x is None:
        return "-"
    x = float(x)
    if not math.isfinite(x):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if x == 0.0:
        return "0"
    if abs(x) >= 10**digits:
        return f"{x:.0f}"
    if abs(x) < 1e-3:
        return f"{x:.{max(digits - 2, 0)}e}"
    decimals = max(digits - 1 - math.floor(math.log10(abs(x))), 0)
    text = f"{x:.{decimals}f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def format_time(t_s: float | None) -> str:
    """A show time to the millisecond, trailing zeros dropped (``15.125``, ``12``)."""
    if t_s is None or not math.isfinite(t_s):
        return "-"
    return f"{t_s:.3f}".rstrip("0").rstrip(".")


@dataclass(frozen=True)
class CheckLine:
    """One check's summary: its worst case against its limit (a pass says how much room is
    left).

    Attributes
    ----------
    check
        The check's id.
    passed
        No finding for this check.
    findings
        Number of findings of this check.
    quantity
        What ``value`` is (``"min distance"``, ``"max horizontal speed"``); None when the check
        has no figure.
    value, limit, unit
        The worst case and the limit it is held to (``unit`` of both).
    margin
        Room left before the limit, in ``unit``: ``value - limit`` for a minimum,
        ``limit - value`` for a maximum (negative on a failure).
    relation
        ``">="`` (a minimum) or ``"<="`` (a maximum).
    t_s, drones, trial
        When (show time, s), which drones (1-based) and which Monte Carlo trial (0-based).
    """

    check: str
    passed: bool
    findings: int = 0
    quantity: str | None = None
    value: float | None = None
    limit: float | None = None
    unit: str = ""
    margin: float | None = None
    relation: str = ""
    t_s: float | None = None
    drones: tuple[int, ...] = ()
    trial: int | None = None

    @property
    def relative_margin(self) -> float:
        """``margin / |limit|`` (-inf for a failure without numbers, +inf for a pass without)."""
        if self.margin is None or self.limit is None:
            return math.inf if self.passed else -math.inf
        return self.margin / max(abs(self.limit), 1e-9)

    def text(self) -> str:
        """``min distance 3.18 m >= 3 m, margin 0.18 m at t = 13 s, drones 14-15``."""
        if self.quantity is None or self.value is None:
            words = "no findings" if self.passed else "failed"
        else:
            u = f" {self.unit}" if self.unit else ""
            words = f"{self.quantity} {format_number(self.value)}{u}"
            if self.limit is not None:
                ok = self.margin is None or self.margin >= 0
                rel = self.relation if ok else {">=": "<", "<=": ">"}.get(self.relation, "")
                words += f" {rel} {format_number(self.limit)}{u}"
            if self.margin is not None:
                words += f", margin {format_number(self.margin)}{u}"
        if self.t_s is not None:
            words += f" at t = {format_time(self.t_s)} s"
        if self.drones:
            words += (f", drone {self.drones[0]}" if len(self.drones) == 1
                      else f", drones {'-'.join(str(d) for d in self.drones[:6])}")
        if self.trial is not None:
            words += f", trial {self.trial}"
        if self.findings > 1:
            words += f" ({self.findings} findings)"
        return words


#: Checks measured by a figure: check -> (figure path, quantity, unit, relation, limit name,
#: time figure, drones figure). Limits: "min_distance" (safety.min_distance_m), "rho_min",
#: "max_altitude", "ground" (0), "min_nav", "h_speed", "v_speed", "accel" (effective limits).
_FIGURES: dict[str, tuple[tuple[str, ...], str, str, str, str,
                          tuple[str, ...] | None, tuple[str, ...] | None]] = {
    "min_distance": (("min_distance_m",), "min distance", "m", ">=", "min_distance",
                     ("min_distance_t_s",), ("min_distance_drones",)),
    "horizontal_speed": (("max_horizontal_speed_m_s",), "max horizontal speed", "m/s", "<=",
                         "h_speed", None, None),
    "vertical_speed": (("max_vertical_speed_m_s",), "max vertical speed", "m/s", "<=",
                       "v_speed", None, None),
    "acceleration": (("max_accel_m_s2",), "max acceleration", "m/s^2", "<=", "accel", None, None),
    "altitude": (("max_altitude_m",), "max altitude", "m", "<=", "max_altitude", None, None),
    "ground": (("min_altitude_m",), "min altitude", "m", ">=", "ground", None, None),
    "sim_min_distance": (("sim", "min_distance_m"), "simulated min distance", "m", ">=",
                         "min_distance", ("sim", "min_distance_t_s"),
                         ("sim", "min_distance_drones")),
    "sim_collision": (("sim", "min_distance_m"), "simulated min distance", "m", ">=", "rho_min",
                      ("sim", "min_distance_t_s"), ("sim", "min_distance_drones")),
    "sim_speed": (("sim", "max_horizontal_speed_m_s"), "simulated max horizontal speed", "m/s",
                  "<=", "h_speed", None, None),
    "link_loss": (("link_loss", "min_distance_m"), "min distance after a link loss", "m", ">=",
                  "rho_min", ("link_loss", "loss_t_s"), ("link_loss", "drones")),
    "mc_min_distance": (("monte_carlo", "worst", "min_distance_m", "value"),
                        "worst trial's min distance", "m", ">=", "min_distance", None, None),
    "mc_collision": (("monte_carlo", "worst", "min_distance_m", "value"),
                     "worst trial's min distance", "m", ">=", "rho_min", None, None),
    "mc_speed": (("monte_carlo", "worst", "max_horizontal_speed_m_s", "value"),
                 "worst trial's max horizontal speed", "m/s", "<=", "h_speed", None, None),
}


def _figure(figures: dict[str, Any], path: tuple[str, ...] | None) -> Any:
    if not path:
        return None
    node: Any = figures
    for key in path:
        if not isinstance(node, dict) or key not in node:
            return None
        node = node[key]
    return node


def _limits(show: Any) -> dict[str, float]:
    """The limits the checks are held to, by the names of :data:`_FIGURES`."""
    if show is None:
        return {"ground": 0.0}
    from showctl.show.limits import effective_limits

    eff = effective_limits(show)
    s = show.safety
    return {
        "min_distance": float(s.min_distance_m),
        "rho_min": float(show.controller.avoidance.rho_min),
        "max_altitude": float(s.max_altitude_m),
        "ground": 0.0,
        "h_speed": float(eff.max_horizontal_speed_m_s),
        "v_speed": float(eff.max_vertical_speed_m_s),
        "accel": float(eff.max_accel_m_s2),
    }


def _margin(value: float | None, limit: float | None, relation: str) -> float | None:
    if value is None or limit is None or not math.isfinite(value) or not math.isfinite(limit):
        return None
    return value - limit if relation == ">=" else limit - value


def finding_margin(f: Finding) -> float:
    """How far a finding is past its limit (more negative is worse; -inf without numbers)."""
    if f.value is None or f.limit is None:
        return -math.inf
    if not (math.isfinite(f.value) and math.isfinite(f.limit)):
        return -math.inf
    return -abs(f.value - f.limit) / max(abs(f.limit), 1e-9)


def worst_first(findings: list[Finding]) -> list[Finding]:
    """The findings of one check, worst (furthest past its limit) first; stable for ties."""
    return sorted(findings, key=finding_margin)


def check_lines(report: PreflightReport, show: Any = None) -> list[CheckLine]:
    """One :class:`CheckLine` per check that ran: failed checks first, worst (relative to its
    limit) first, then the passed ones in the order they ran.

    A failed check's line is its worst finding; a passed check's line is its figure against the
    limit (``show`` gives the limits; without it a pass has no margin).
    """
    by_check: dict[str, list[Finding]] = {}
    for f in report.findings:
        by_check.setdefault(f.check, []).append(f)
    limits = _limits(show)
    order = list(dict.fromkeys([*report.checks, *by_check]))
    lines: list[CheckLine] = []
    for check in order:
        spec = _FIGURES.get(check)
        fs = by_check.get(check)
        if fs:
            w = worst_first(fs)[0]
            rel = ""
            if spec is not None:
                rel = spec[3]
            elif w.value is not None and w.limit is not None:
                rel = ">=" if w.value < w.limit else "<="
            quantity = spec[1] if spec else check.replace("_", " ")
            if "horizontal speed" in quantity and "vertical speed" in w.message:
                # sim_speed / mc_speed: the worst finding is the vertical one
                quantity = quantity.replace("horizontal speed", "vertical speed")
            lines.append(CheckLine(
                check, False, len(fs), quantity,
                w.value, w.limit, w.unit, _margin(w.value, w.limit, rel), rel, w.t_s, w.drones,
                w.trial))
            continue
        if spec is None:
            lines.append(CheckLine(check, True))
            continue
        path, quantity, unit, rel, lim_name, t_path, d_path = spec
        value = _figure(report.figures, path)
        if not isinstance(value, (int, float)):
            lines.append(CheckLine(check, True))
            continue
        limit = limits.get(lim_name)
        t = _figure(report.figures, t_path)
        drones = _figure(report.figures, d_path) or ()
        trial = None
        if check.startswith("mc_") and len(path) >= 3:
            trial = _figure(report.figures, (*path[:-1], "trial"))
        lines.append(CheckLine(
            check, True, 0, quantity, float(value), limit, unit,
            _margin(float(value), limit, rel), rel,
            float(t) if isinstance(t, (int, float)) else None,
            tuple(int(d) for d in drones), trial if isinstance(trial, int) else None))
    failed = sorted((c for c in lines if not c.passed), key=lambda c: c.relative_margin)
    return failed + [c for c in lines if c.passed]


def format_header(report: PreflightReport, show: Any = None) -> str:
    """``SHOW: 27 checks, 2 failed; min distance 3.18 m``: the closest approach said as the
    ``min_distance`` summary line says it."""
    lines = {c.check: c for c in check_lines(report, show)}
    failed = report.failed_checks()
    head = f"{report.show or 'show'}: {len(report.checks)} checks"
    head += f", {len(failed)} failed" if failed else ", all passed"
    md = lines.get("min_distance")
    if md is not None and md.value is not None:
        head += f"; min distance {format_number(md.value)} m"
    sim = lines.get("sim_min_distance")
    if sim is not None and sim.value is not None:
        head += f"; simulated {format_number(sim.value)} m"
    return head


def format_report(report: PreflightReport, show: Any = None, max_rows: int = 5) -> str:
    """The whole text report: the header, one summary line per check (failed first, worst
    first), then each failed check's findings, worst first (at most ``max_rows`` each; all of
    them are in the JSON). Monte Carlo trials are numbered from 0, as in the JSON."""
    lines = check_lines(report, show)
    width = max([len(c.check) for c in lines] + [5])
    out = [format_header(report, show), ""]
    out.append(f"result  {'check'.ljust(width)}  summary")
    out.append(f"------  {'-' * width}  -------")
    for c in lines:
        out.append(f"{'pass' if c.passed else 'FAIL':6}  {c.check.ljust(width)}  {c.text()}")
    failed = [c for c in lines if not c.passed]
    if failed:
        by_check: dict[str, list[Finding]] = {}
        for f in report.findings:
            by_check.setdefault(f.check, []).append(f)
        rows: list[Finding] = []
        more: list[str] = []
        for c in failed:
            fs = worst_first(by_check.get(c.check, []))
            rows += fs[:max_rows]
            if len(fs) > max_rows:
                more.append(f"{len(fs) - max_rows} more {c.check}")
        out += ["", "findings, by check, worst first"
                + (" (Monte Carlo trials numbered from 0)" if any(
                    f.trial is not None for f in rows) else "") + ":",
                format_table(rows, max_rows=len(rows))]
        if more:
            out.append("... and " + ", ".join(more) + " (all in --json)")
    return "\n".join(out)


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> None:
    """Deprecated name of :func:`showctl.outputs.write_json` (kept while the preflight CLI
    imports it)."""
    write_json(path, data)

