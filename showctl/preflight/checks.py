"""The entry points that combine the check families into one report."""

from __future__ import annotations

from showctl.preflight.plan import plan_checks
from showctl.preflight.report import PreflightReport
from showctl.preflight.static import DT_S, reference_checks
from showctl.show.model import Show


def static_checks(show: Show, *, dt_s: float = DT_S) -> PreflightReport:
    """Every check that needs no flight: the plan and the reference trajectories.

    Parameters
    ----------
    show
        The loaded show.
    dt_s
        Sampling step of the reference checks, s (guaranteed between samples whatever it is).

    Returns
    -------
    PreflightReport
        ``passed`` only if every plan and reference check passed.
    """
    rep = plan_checks(show)
    rep.extend(reference_checks(show, dt_s=dt_s))
    return rep
