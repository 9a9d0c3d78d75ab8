"""Closed-loop simulation over the Backend protocol (the same loop ``fly`` can run).

:func:`closed_loop` is the loop: read states from a :class:`showctl.sim.backend.Backend`, step
the :class:`showctl.control.FormationController`, send the setpoints, at a fixed period ``dt``.
Time is injected: with no ``pace`` it runs in virtual time as fast as it can; ``fly`` passes a
pacing function that sleeps until each tick. :func:`simulate` runs it on the in-process plant
(:class:`showctl.sim.plant.DoubleIntegratorBackend`).

Everything is show frame ENU (m, m/s, m/s^2).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from showctl.kernel import kernel_name
from showctl.sim.backend import Backend, Setpoints
from showctl.sim.blockref import BlockReference
from showctl.sim.fast import final_frame, fused_supported, run_fused
from showctl.sim.metrics import FlightMonitor, SimMetrics
from showctl.sim.plant import DoubleIntegratorBackend, VehicleResponse, make_plant

if TYPE_CHECKING:  # control imports showctl.sim.backend: imported lazily to avoid a cycle
    from showctl.control.gains import GainReport
    from showctl.control.law import FormationController, LawTerms


Observer = Callable[[int, float, np.ndarray, np.ndarray, Setpoints, "LawTerms | None"], None]


def closed_loop(
    controller: FormationController,
    backend: Backend,
    *,
    t0_s: float,
    dt_s: float,
    steps: int,
    observer: Observer | None = None,
    pace: Callable[[float], None] | None = None,
    active: Callable[[], np.ndarray | None] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run ``steps`` loop ticks: states in, setpoints out.

    Parameters
    ----------
    controller
        The formation controller.
    backend
        Anything with ``states()`` and ``send(setpoints)``.
    t0_s, dt_s
        Show time of the first tick and the period, s.
    steps
        Number of ticks.
    observer
        Called every tick as ``observer(k, t_s, pos, vel, setpoints, terms)`` before the
        setpoints are sent.
    pace
        Called with the show time of the next tick before it starts (e.g. sleep until then);
        None runs in virtual time.
    active
        Returns the ``(N,)`` active mask (or None) at each tick.

    Returns
    -------
    pos_enu_m, vel_enu_m_s
        The states after the last tick.
    """
    for k in range(steps):
        t = t0_s + k * dt_s
        if pace is not None:
            pace(t)
        pos, vel = backend.states()
        sp = controller.step(t, pos, vel, dt_s, active() if active is not None else None)
        if observer is not None:
            observer(k, t, pos, vel, sp, controller.last)
        backend.send(sp)
    return backend.states()


@dataclass
class SimResult:
    """A simulated flight.

    Attributes
    ----------
    t_s
        ``(T,)`` recorded frame times, s (every ``record_every`` steps, and the end).
    pos_enu_m, vel_enu_m_s
        ``(T, N, 3)`` positions (m) and velocities (m/s), show frame ENU.
    accel_enu_m_s2
        ``(T, N, 3)`` commanded acceleration from each frame on, m/s^2 (zeros at the end).
    h_enu_m
        ``(T, N, 3)`` reference offsets, m.
    avoid_accel_m_s2
        ``(T, N, 3)`` avoidance term (repulsion + tangential, before saturation), m/s^2.
    pos, vel, accel, h, avoid
        Read-only aliases of the five above (the names before units were in them).
    step_t_s, step_min_distance_m, formation_t_s, formation_error_m, mean_u_m_s2, max_u_m_s2
        Per-step series (every step; formation error every ``formation_every`` steps; the
        control series have one entry less than ``step_t_s``: none at the final state).
    metrics
        The flight's metrics (:class:`showctl.sim.metrics.SimMetrics`).
    gain_report
        Verification of the gains used.
    dt_s, steps, record_every
        Step, number of steps, recording decimation.
    avoidance, anchoring
        Whether avoidance and anchoring were on.
    """

    t_s: np.ndarray
    pos_enu_m: np.ndarray
    vel_enu_m_s: np.ndarray
    accel_enu_m_s2: np.ndarray
    h_enu_m: np.ndarray
    avoid_accel_m_s2: np.ndarray
    step_t_s: np.ndarray
    step_min_distance_m: np.ndarray
    formation_t_s: np.ndarray
    formation_error_m: np.ndarray
    mean_u_m_s2: np.ndarray
    max_u_m_s2: np.ndarray
    metrics: SimMetrics
    gain_report: GainReport | None
    dt_s: float
    steps: int
    record_every: int
    avoidance: bool
    anchoring: bool
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def pos(self) -> np.ndarray:
        """Alias of :attr:`pos_enu_m`."""
        return self.pos_enu_m

    @property
    def vel(self) -> np.ndarray:
        """Alias of :attr:`vel_enu_m_s`."""
        return self.vel_enu_m_s

    @property
    def accel(self) -> np.ndarray:
        """Alias of :attr:`accel_enu_m_s2`."""
        return self.accel_enu_m_s2

    @property
    def h(self) -> np.ndarray:
        """Alias of :attr:`h_enu_m`."""
        return self.h_enu_m

    @property
    def avoid(self) -> np.ndarray:
        """Alias of :attr:`avoid_accel_m_s2`."""
        return self.avoid_accel_m_s2


def auto_record_every(n: int, steps: int, budget: int = 2_000_000) -> int:
    """Recording decimation so that ``frames * N <= budget`` drone-frames per array."""
    return max(1, math.ceil((steps + 1) * n / budget))


def simulate(
    show: Any,
    *,
    dt_s: float = 0.02,
    avoidance: bool | None = None,
    anchoring: bool | None = None,
    duration_s: float | None = None,
    record_every: int | None = None,
    formation_every: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    clock: Callable[[], float] = time.perf_counter,
    response: VehicleResponse | None = None,
    kernel: str | None = None,
) -> SimResult:
    """Simulate a show in closed loop on in-process double integrators.

    Parameters
    ----------
    show
        A loaded ``showctl.show.Show``.
    dt_s
        Loop period and integration step, s.
    avoidance, anchoring
        Override the show's settings (``None`` keeps them).
    duration_s
        Simulated time, s (default: the show's ``duration_s``).
    record_every
        Keep every k-th frame in the result (default: automatic, bounded memory).
    formation_every
        Store the exact formation error every k steps (default: every step up to 256 drones,
        else about every 0.25 s); the time to formation is decided at every step regardless.
    progress
        Called as ``progress(step, steps)`` about 100 times.
    clock
        Wall clock for ``wall_s`` only (injected; not used for the loop).
    response
        The simulated vehicles' response (lag, latency). Default: the ideal double integrator
        for ``method: apf`` (the seed paper's plant), and the response the barrier assumes
        (``controller.avoidance.lag_s``, ``latency_s``) for ``method: barrier``; the barrier
        then assumes this one too.
    kernel
        ``numpy`` (the reference) or ``numba`` (the compiled kernels of :mod:`showctl.kernel`,
        the same results to rounding); None: :func:`showctl.kernel.kernel_name` (the
        ``SHOWCTL_KERNEL`` environment variable, else numba when installed).

    Returns
    -------
    SimResult

    Raises
    ------
    showctl.errors.GainError
        When the gains do not stabilise the show's graph.
    """
    from showctl.control.adapter import controller_from_show, response_for_show
    from showctl.control.gains import GainReport

    if response is None:
        response = response_for_show(show)
    ctrl = controller_from_show(show, anchoring=anchoring, avoidance=avoidance, dt_s=dt_s,
                                response=response)
    if kernel is not None:
        ctrl.kernel = kernel_name(kernel)
    if ctrl.kernel == "numba" and ctrl.safety_filter is not None:
        # method: barrier: the filter's paths and pair test compiled (the same commands)
        from showctl.control.safety import barrier_filter

        ctrl.safety_filter = barrier_filter(ctrl.safety_filter.params, ctrl.safety_filter.n,
                                            kernel="numba")
    if hasattr(show.reference, "sample"):
        sampler = None
        if ctrl.kernel == "numba" and ctrl.safety_filter is None:
            # (the barrier's discrete choices would amplify the sampler's rounding: with it
            # the reference stays numpy's and the law's kernel is bit-identical)
            from showctl.kernel.reference import CompiledSampler

            sampler = CompiledSampler.of(show.reference)
        ctrl.reference = BlockReference(show.reference, t0_s=0.0, dt_s=dt_s, sampler=sampler)
    p = ctrl.params
    n = p.n
    dur = float(show.duration_s if duration_s is None else duration_s)
    steps = max(1, int(round(dur / dt_s)))
    rec = record_every or auto_record_every(n, steps)
    if formation_every is None:
        formation_every = 1 if n <= 256 else max(1, int(round(0.25 / dt_s)))
    mon = FlightMonitor(
        n,
        p.avoidance.rho_min,
        float(show.safety.formation_tolerance_m),
        p.anchored,
        formation_every=formation_every,
    )
    nrec = steps // rec + 1 + (1 if steps % rec else 0)
    out_t = np.zeros(nrec)
    out_pos = np.zeros((nrec, n, 3))
    out_vel = np.zeros((nrec, n, 3))
    out_acc = np.zeros((nrec, n, 3))
    out_h = np.zeros((nrec, n, 3))
    out_av = np.zeros((nrec, n, 3))
    ref = show.reference
    avoid_on = p.avoidance.enabled
    tick = max(1, steps // 100)

    def observe(k: int, t: float, pos: np.ndarray, vel: np.ndarray, sp: Setpoints,
                terms: LawTerms | None) -> None:
        h = terms.reference_m if terms is not None else ref.h(t)
        av = terms.avoidance if (terms is not None and avoid_on) else None
        mon.update(t, pos, h, sp.accel_enu_m_s2, av)
        if k % rec == 0:
            slot = k // rec
            out_t[slot] = t
            out_pos[slot] = pos
            out_vel[slot] = vel
            out_acc[slot] = sp.accel_enu_m_s2
            out_h[slot] = h
            if av is not None:
                out_av[slot] = av
        if progress is not None and k % tick == 0:
            progress(k, steps)

    backend = make_plant(np.asarray(show.initial_enu_m, dtype=float), dt_s=dt_s,
                         response=response)
    w0 = clock()
    if fused_supported(ctrl, backend, ctrl.reference):
        assert isinstance(backend, DoubleIntegratorBackend)
        assert isinstance(ctrl.reference, BlockReference)

        def py_tick(k: int) -> None:
            t = k * dt_s
            pos, vel = backend.states()
            sp = ctrl.step(t, pos, vel, dt_s, None)
            observe(k, t, pos, vel, sp, ctrl.last)
            backend.send(sp)

        def after(lo: int, hi: int) -> None:
            if progress is not None:
                for k in range(lo + (-lo) % tick, hi, tick):
                    progress(k, steps)

        lists = run_fused(ctrl, backend, mon, ctrl.reference, t0_s=0.0, dt_s=dt_s,
                          steps=steps, rec=rec,
                          outs={"t": out_t, "pos": out_pos, "vel": out_vel, "acc": out_acc,
                                "h": out_h, "av": out_av},
                          avoid_on=avoid_on, py_tick=py_tick, after=after)
        pos, vel = backend.states()
        t_end = steps * dt_s
        h_end = ref.h(t_end)
        final_frame(mon, lists, t_end, pos, h_end)
    else:
        pos, vel = closed_loop(ctrl, backend, t0_s=0.0, dt_s=dt_s, steps=steps,
                               observer=observe)
        t_end = steps * dt_s
        h_end = ref.h(t_end)
        mon.update(t_end, pos, h_end, None, None)
    slot = (steps - 1) // rec + 1
    wall = clock() - w0
    out_t[slot], out_pos[slot], out_vel[slot], out_h[slot] = t_end, pos, vel, h_end
    slot += 1
    if progress is not None:
        progress(steps, steps)
    params: dict[str, Any] = {
        "k1": p.k1, "k2": p.k2, "k3": p.k3, "b": p.avoidance.b, "rho_min": p.avoidance.rho_min,
        "d": p.avoidance.d, "delta": p.avoidance.delta}
    filt = ctrl.safety_filter
    if filt is not None:  # method: barrier (apf results keep exactly their keys)
        params |= {
            "method": "barrier", "keep_m": filt.params.keep_m,
            "lag_s": filt.params.response.lag_s, "latency_s": filt.params.response.latency_s,
            "barrier_braking_drone_ticks": filt.braking_drone_ticks,
            "barrier_unresolved_pair_ticks": filt.unresolved_pair_ticks,
            "barrier_initial_unsafe_pairs": filt.initial_unsafe_pairs,
            "barrier_min_predicted_m": filt.min_predicted_m,
        }
    if response is not None and not response.ideal:
        params |= {"plant_lag_s": response.lag_s, "plant_latency_s": response.latency_s}
    metrics = SimMetrics.of(mon.result(), dt_s=dt_s, wall_s=wall, duration_s=t_end,
                            avoidance=avoid_on)
    return SimResult(
        t_s=out_t[:slot],
        pos_enu_m=out_pos[:slot],
        vel_enu_m_s=out_vel[:slot],
        accel_enu_m_s2=out_acc[:slot],
        h_enu_m=out_h[:slot],
        avoid_accel_m_s2=out_av[:slot],
        step_t_s=np.asarray(mon.t_s),
        step_min_distance_m=np.asarray(mon.step_min_distance_m),
        formation_t_s=np.asarray(mon.formation_t_s),
        formation_error_m=np.asarray(mon.formation_error_m),
        mean_u_m_s2=np.asarray(mon.mean_u_m_s2),
        max_u_m_s2=np.asarray(mon.max_u_m_s2),
        metrics=metrics,
        gain_report=ctrl.gain_report if isinstance(ctrl.gain_report, GainReport) else None,
        dt_s=dt_s,
        steps=steps,
        record_every=rec,
        avoidance=avoid_on,
        anchoring=p.anchored,
        params=params,
    )
