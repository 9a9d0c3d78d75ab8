"""``showctl preflight``: prove a show safe before anyone arms.

Static checks of the plan and of the reference trajectories (guaranteed between samples), the
simulated closed loop (and ``--trials`` Monte Carlo flights) with the link-loss forecast
(``link_loss``: a total loss of the ground station at the worst moment, per firmware), and with
``--udp``/``--tcp`` the live vehicles (and, with the simulation, their failsafe parameters against
the show's policy: ``failsafe``, a line per vehicle). Exit 0 only if every check passes, 1 with
findings, 2 on bad input.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer

from showctl.cli._app import (
    MAX_SEED,
    MAX_TRIALS,
    app,
    bounded_int,
    check_steps,
    finite,
    guarded,
    output_file,
    signing_key,
)
from showctl.errors import UsageError


@app.command("preflight")
@guarded
def preflight_cmd(
    show_path: Annotated[Path, typer.Argument(metavar="SHOW", help="Show file (YAML).")],
    json_out: Annotated[
        Path | None, typer.Option("--json", metavar="OUT", callback=output_file(),
                                  help="Write the report as JSON.")
    ] = None,
    trials: Annotated[
        int, typer.Option("--trials", metavar="N", callback=bounded_int(0, MAX_TRIALS),
                          help="Monte Carlo flights (noise, wind, latency, placement).")
    ] = 0,
    seed: Annotated[int, typer.Option("--seed", metavar="S", callback=bounded_int(0, MAX_SEED),
                                      help="Seed of the trials.")] = 0,
    workers: Annotated[
        int | None, typer.Option("--workers", metavar="K", callback=bounded_int(1, 1024),
                                 help="Run the trials on an embedded dask.distributed cluster "
                                      "of K worker processes.")
    ] = None,
    scheduler: Annotated[
        str | None, typer.Option("--scheduler", metavar="tcp://HOST:PORT",
                                 help="Run the trials on an existing dask.distributed cluster "
                                      "(see docs/performance.md).")
    ] = None,
    dt: Annotated[
        float, typer.Option("--dt", metavar="S", callback=finite(ge=1e-3, le=60, unit="s"),
                            help="Sampling step of the reference checks, s (exact anyway).")
    ] = 0.25,
    no_sim: Annotated[
        bool, typer.Option("--no-sim", help="Skip the simulated closed loop.")
    ] = False,
    udp: Annotated[
        list[str] | None,
        typer.Option("--udp", metavar="SPEC",
                     help="Live checks: UDP ports (14540-14549) or HOST:PORT, as for fly."),
    ] = None,
    tcp: Annotated[
        list[str] | None,
        typer.Option("--tcp", metavar="HOST:PORT[,...]", help="Live checks: TCP (ArduPilot)."),
    ] = None,
    flavor: Annotated[
        str, typer.Option("--flavor", help="Required autopilot: auto, px4, ardupilot.")
    ] = "auto",
    signing_key: Annotated[
        str | None, typer.Option("--signing-key", metavar="HEX", callback=signing_key(),
                                 help="MAVLink 2 signing key.")
    ] = None,
    timeout: Annotated[
        float, typer.Option("--timeout", metavar="S", callback=finite(ge=0.1, le=3600, unit="s"),
                            help="Live checks: how long to wait for the vehicles, s.")
    ] = 10.0,
    report_out: Annotated[
        Path | None, typer.Option("--report", metavar="OUT.html",
                                  callback=output_file(".html", ".htm"),
                                  help="Also write the report as an HTML page with the 3D "
                                       "viewer, the findings marked on its timeline.")
    ] = None,
) -> None:
    """Check a show (and optionally its vehicles) before arming; exit 1 on any finding."""
    report, show = _preflight(
        show_path, trials=trials, seed=seed, dt_s=dt, sim=not no_sim, udp=udp or [],
        tcp=tcp or [], flavor=flavor, signing_key=signing_key, timeout_s=timeout,
        echo=lambda s: typer.echo(s, err=True), workers=workers, scheduler=scheduler,
    )
    from showctl.outputs import write_json
    from showctl.preflight.report import format_report

    if json_out is not None:
        write_json(json_out, report.as_dict())
    if report_out is not None:
        from showctl.outputs import atomic_output
        from showctl.render.replay import replay_from_show
        from showctl.viewer import report_html

        replay = replay_from_show(show)  # the show loaded once, for the checks and the page
        with atomic_output(report_out, "w") as fh:
            fh.write(report_html(report, replay, show))
    typer.echo(format_report(report, show))
    for row in report.figures.get("failsafe", []):
        got = ", ".join(
            f"{k} {'-' if row['read_back'].get(k) is None else format(row['read_back'][k], 'g')}"
            + ("" if row["read_back"].get(k) == v else f" (wanted {v:g})")
            for k, v in row["wanted"].items())
        typer.echo(f"failsafe {row['vehicle']}: {'ok' if row['ok'] else 'DIFFERS'}: {got}")
    if report.passed:
        typer.echo("PASS: every check passed")
        return
    typer.echo(f"FAIL: {len(report.findings)} findings in {', '.join(report.failed_checks())}")
    raise typer.Exit(1)


def run_preflight(
    show_path: Path,
    *,
    trials: int = 0,
    seed: int = 0,
    dt_s: float = 0.25,
    sim: bool = True,
    udp: Sequence[str] = (),
    tcp: Sequence[str] = (),
    flavor: str = "auto",
    signing_key: str | None = None,
    timeout_s: float = 10.0,
    echo: Any = None,
    workers: int | None = None,
    scheduler: str | None = None,
) -> Any:
    """Everything ``showctl preflight`` does, returning the :class:`PreflightReport`.

    ``workers``/``scheduler`` run the Monte Carlo trials on dask.distributed
    (:class:`showctl.dist.Cluster`); the findings are the same.
    """
    return _preflight(
        show_path, trials=trials, seed=seed, dt_s=dt_s, sim=sim, udp=udp, tcp=tcp,
        flavor=flavor, signing_key=signing_key, timeout_s=timeout_s, echo=echo,
        workers=workers, scheduler=scheduler)[0]


def _preflight(
    show_path: Path,
    *,
    trials: int,
    seed: int,
    dt_s: float,
    sim: bool,
    udp: Sequence[str],
    tcp: Sequence[str],
    flavor: str,
    signing_key: str | None,
    timeout_s: float,
    echo: Any,
    workers: int | None,
    scheduler: str | None,
) -> tuple[Any, Any]:
    """:func:`run_preflight`, returning ``(report, show)``: the show file is loaded once, and
    the command renders its table (and its HTML page) from the same show."""
    from showctl.dist import Cluster
    from showctl.link.autopilots import FLAVORS
    from showctl.preflight import closed_loop_checks, live_checks, static_checks
    from showctl.preflight.live import LIVE_CHECKS
    from showctl.show import load_show

    if flavor not in FLAVORS:
        raise UsageError(f"--flavor: expected auto, px4 or ardupilot, got {flavor!r}")
    if not 0 <= trials <= MAX_TRIALS:
        raise UsageError(f"--trials {trials}: expected 0..{MAX_TRIALS}")
    if not 0 <= seed <= MAX_SEED:
        raise UsageError(f"--seed {seed}: expected 0..{MAX_SEED}")
    if not (math.isfinite(dt_s) and dt_s >= 1e-3):
        raise UsageError(f"--dt {dt_s:g}: expected a finite step >= 0.001 s")
    cluster = Cluster(workers=workers, scheduler=scheduler)
    show = load_show(show_path)
    check_steps("--dt", float(show.duration_s), dt_s)
    report = static_checks(show, dt_s=dt_s)
    if sim or trials:
        say = echo or (lambda s: None)

        finished = [0]

        def progress(trial: int, total: int) -> None:  # trials are numbered from 0
            finished[0] += 1
            say(f"Monte Carlo: trial {trial} (of 0-{total - 1}) done, {finished[0]}/{total}")

        report.extend(closed_loop_checks(show, trials=trials, seed=seed, progress=progress,
                                         cluster=cluster))
    reports: dict[str, Any] = {}
    if sim:
        from showctl.preflight.live import link_loss_checks

        aps = ("px4", "ardupilot") if flavor == "auto" else (flavor,)
        ll, reports = link_loss_checks(show, aps)
        report.extend(ll)
    if udp or tcp:
        from showctl.flight.discovery import survey

        found = survey(
            show, udp=udp, tcp=tcp, flavor=flavor, signing_key=signing_key,
            timeout_s=timeout_s, warn=echo,
        )
        report.checks += [c for c in LIVE_CHECKS if c not in report.checks]
        report.findings += live_checks(show, found.statuses, found.vehicle_of_drone, flavor=flavor)
        report.figures["vehicles_heard"] = len(found.statuses)
        if sim:  # the layered return's heights come from the simulated flight
            report.extend(_failsafe_live(show, found, reports, udp=udp, tcp=tcp, flavor=flavor,
                                         signing_key=signing_key, timeout_s=timeout_s))
    return report, show


def _failsafe_live(show: Any, found: Any, reports: dict[str, Any], **link: Any) -> Any:
    """The ``failsafe`` check: each assigned vehicle's failsafe parameters read back and held
    against the show's policy (the layered return's heights from the forecast)."""
    from showctl.flight.failsafe import read_failsafe
    from showctl.preflight.live import (
        FAILSAFE_CHECK,
        failsafe_findings,
        failsafe_wanted,
        link_loss_report,
    )
    from showctl.preflight.report import PreflightReport

    aps = {s.autopilot for s in found.statuses if s.autopilot in ("px4", "ardupilot")}
    for ap in sorted(aps - set(reports)):
        reports[ap] = link_loss_report(show, autopilot=ap)
    wanted = {ap: failsafe_wanted(show, r) for ap, r in reports.items()}
    checks = read_failsafe(show, found.statuses, found.vehicle_of_drone.tolist(), wanted,
                           **link)
    rep = PreflightReport(checks=[FAILSAFE_CHECK])
    rep.findings += failsafe_findings([c for _, c in checks], [d for d, _ in checks])
    rep.figures["failsafe"] = [
        {"drone": d, "vehicle": c.vehicle, "ok": c.ok, "wanted": c.wanted,
         "read_back": c.read_back}
        for d, c in checks
    ]
    return rep
