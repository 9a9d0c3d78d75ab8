"""Speed and memory of the closed loop: drone-steps per second against N, compiled and numpy.

Scenario: a 3D grid show (spacing 2.5 m, jittered start) expanding to a 4 m grid over 10 s,
undirected knn graph (k = 6), anchored, gains designed, avoidance on with d = 3 m so that every
grid neighbour is inside d at the start (the avoidance term is active). Measured in one process,
each figure beside its baseline from the same run:

* ``simulate``: :func:`showctl.sim.simulate` with its streaming metrics (what ``showctl
  simulate`` runs) with the numba kernels (``simulate_numba_*``) and the numpy reference
  (``simulate_numpy_*``, up to 5000 drones), wall and process CPU time per step, and their
  ratio; the growth exponent of the compiled time per step from 1,000 to 100,000 drones
  (:func:`growth_series`: the same grid with a ring graph, time per step differential);
* ``loop``: ``FormationController.step`` + the double-integrator backend, tick by tick in
  Python (what ``fly`` runs; the law compiled or not);
* ``dense``: a plain dense N x N numpy version of the same law, for N <= 1000;
* ``barrier``: the same show with ``controller.avoidance.method: barrier`` (the law's command
  through the safety filter, on vehicles with the 0.5 s lag and 0.1 s latency it assumes),
  beside the APF loop, with the numpy filter and the compiled one (``compiled_*``): the
  filter's cost per drone-step, wall and CPU; at N = 1000 and on
  ``shows/crossing_100_barrier.yaml`` also the filter alone (``filter_*``: the loop's inputs
  replayed through both filters, thread CPU time, and their largest command difference);
* ``ten_minute_show``: ``benchmarks/bench_preflight.py``'s 1000-drone, 10-minute show simulated
  at 50 Hz whole with the kernels, and its first minute with numpy (times 10 for the baseline);
* memory: peak traced allocation (tracemalloc, numpy side; the kernels' own scratch is listed
  as ``kernel_scratch_bytes_per_drone``) per drone;
* ``first_run``: a fresh process with an empty numba cache (what CI pays) against one with
  the cache written.

Wall clock is best of repeats on a shared machine; the thread's CPU time discounts waiting
for a core. Prints one JSON object.

Run: ``python benchmarks/bench_sim.py [--quick] [--barrier] [--ten-minute]`` (``--barrier``:
only the barrier figures, N = 1000 and the crossing; ``--ten-minute``: only the 10-minute show
and the first run's compilation).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
import tracemalloc
from typing import Any

import numpy as np

from showctl.control.adapter import controller_from_show, response_for_show
from showctl.control.law import LawParams
from showctl.outputs import dumps_json
from showctl.show import load_show, load_show_dict
from showctl.sim import BlockReference, make_plant, simulate

SHOWS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "shows")


def grid_show(n: int, seed: int = 0, method: str = "apf") -> Any:
    side = math.ceil(n ** (1.0 / 3.0))
    g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    g = g.astype(float) - (side - 1) / 2.0
    rng = np.random.default_rng(seed)
    start = g * 2.5 + rng.normal(0, 0.1, g.shape) + [0, 0, 20.0]
    raw = {
        "version": 1,
        "name": f"bench grid {n}",
        "drones": n,
        "initial": start.round(4).tolist(),
        "graph": {"kind": "knn", "k": 6},
        "controller": {
            "gains": "auto",
            "avoidance": {"enabled": True, "b": 10, "rho_min": 1.0, "d": 3.0, "delta": 1.0,
                          "method": method},
            "anchoring": {"enabled": True, "k_p": 1.0, "pinned": "all"},
        },
        "limits": {"max_speed_m_s": 8, "max_accel_m_s2": 4},
        "formations": [
            {"t": 0, "offsets": (g * 2.5 + [0, 0, 20.0]).round(4).tolist()},
            {"t": 10, "offsets": (g * 4.0 + [0, 0, 20.0]).round(4).tolist()},
        ],
        "duration_s": 12,
        "safety": {"min_distance_m": 1.0},
    }
    return load_show_dict(raw, path=f"<bench {n}>")


def time_loop(show: Any, steps: int, dt: float, reps: int, compiled_filter: bool = False
              ) -> dict[str, float]:
    """Best and median wall time per step over ``reps`` runs of the same ``steps`` window
    (``compiled_filter``: the barrier filter of :mod:`showctl.kernel.barrier`, as
    ``simulate`` uses with numba; else the numpy filter)."""
    resp = response_for_show(show)  # None (ideal vehicles) for apf, as simulate does
    ctrl = controller_from_show(show, dt_s=dt, response=resp)
    if compiled_filter and ctrl.safety_filter is not None:
        from showctl.control.safety import CompiledBarrierFilter

        ctrl.safety_filter = CompiledBarrierFilter(ctrl.safety_filter.params,
                                                   ctrl.safety_filter.n)
    ctrl.reference = BlockReference(show.reference, t0_s=0.0, dt_s=dt)  # as simulate does
    per_step = []
    cpu_per_step = []
    pairs_active = 0
    for _ in range(reps):
        ctrl.reset()
        be = make_plant(show.initial_enu_m, dt_s=dt, response=resp)
        pairs_active = 0
        t0 = time.perf_counter()
        c0 = time.process_time()
        for k in range(steps):
            pos, vel = be.states()
            sp = ctrl.step(k * dt, pos, vel, dt)
            be.send(sp)
            if ctrl.last is not None:
                pairs_active += int(ctrl.last.in_range.sum())
        per_step.append((time.perf_counter() - t0) / steps)
        cpu_per_step.append((time.process_time() - c0) / steps)
    filt = ctrl.safety_filter
    return {
        "braking_drone_ticks_per_step": (filt.braking_drone_ticks / steps) if filt else 0.0,
        "s_per_step": float(min(per_step)),
        "median_s_per_step": float(np.median(per_step)),
        "cpu_s_per_step": float(min(cpu_per_step)),
        "pairs_in_range_per_step": pairs_active / steps,
        "pair_list_rebuilds_per_run": ctrl.pair_rebuilds,
    }


def dense_law_step(
    p: LawParams,
    lap_dense: np.ndarray,
    pos: np.ndarray,
    vel: np.ndarray,
    h: np.ndarray,
    hd: np.ndarray,
    hdd: np.ndarray,
    dt: float,
) -> np.ndarray:
    """The same law with N x N arrays (baseline, no KD-tree, no sparse matrices)."""
    m = lap_dense + np.diag(p.pin)
    u = -(m @ (p.k1 * (pos - h) + p.k2 * (vel - hd))) + hdd
    av = p.avoidance
    r = pos[:, None, :] - pos[None, :, :]
    rho = np.sqrt((r * r).sum(-1))
    np.fill_diagonal(rho, np.inf)
    inr = rho < av.d
    rho_c = np.maximum(rho, av.rho_min + av.floor_m)
    scale = np.where(inr, av.b / (rho * (rho_c - av.rho_min) ** 2), 0.0)
    u = u + (scale[:, :, None] * r).sum(1)
    cnt = inr.sum(1)
    u = u + av.delta * cnt[:, None] * np.stack([vel[:, 1], -vel[:, 0], np.zeros(len(pos))], 1)
    hn = np.linalg.norm(u, axis=1, keepdims=True)
    a = u * np.minimum(1.0, p.limits.max_accel_m_s2 / np.maximum(hn, 1e-300))
    v = vel + a * dt
    vn = np.linalg.norm(v, axis=1, keepdims=True)
    v = v * np.minimum(1.0, p.limits.max_speed_m_s / np.maximum(vn, 1e-300))
    return (v - vel) / dt


def time_dense(show: Any, steps: int, dt: float) -> dict[str, float]:
    ctrl = controller_from_show(show, dt_s=dt)
    p = ctrl.params
    a = p.adjacency.toarray()
    lap = np.diag(a.sum(1)) - a
    pos = np.array(show.initial_enu_m, dtype=float)
    vel = np.zeros_like(pos)
    ref = show.reference
    t0 = time.perf_counter()
    for k in range(steps):
        h, hd, hdd = ref.state(k * dt)
        acc = dense_law_step(p, lap, pos, vel, h, hd, hdd, dt)
        pos = pos + vel * dt + 0.5 * dt * dt * acc
        vel = vel + acc * dt
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "s_per_step": wall / steps}


def peak_memory(show: Any, steps: int, dt: float, kernel: str = "numba") -> int:
    tracemalloc.start()
    simulate(show, dt_s=dt, duration_s=steps * dt, record_every=10**9, kernel=kernel)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return int(peak)


def kernel_scratch_per_drone(show: Any) -> float:
    """Bytes per drone the compiled run holds outside tracemalloc's view (numba's allocator):
    fourteen ``(N, 3)`` float64 arrays (state copies, reference, law terms, scratch), one int64
    per drone, and five 8-byte entries (pair, candidate, selection, distance) per listed pair,
    the list being the one built at the start (radius ``d`` + two skins)."""
    from showctl.kernel.pairs import cell_pairs

    av = show.raw["controller"]["avoidance"]
    pos = np.ascontiguousarray(show.initial_enu_m, dtype=float)
    pi, _, _ = cell_pairs(pos, float(av["d"]) + 2.0)
    return 14 * 3 * 8 + 8 + 5 * 8 * len(pi) / show.n


def compile_figures() -> dict[str, float]:
    """The first run on a machine (empty numba cache) against a warm one, in fresh processes:
    ``simulate`` of a 100-drone grid (every compiled function of the loop)."""
    import subprocess
    import tempfile

    here = os.path.dirname(os.path.abspath(__file__))
    code = ("import time; t = time.perf_counter(); c = time.process_time(); "
            f"import sys; sys.path.insert(0, {here!r}); from bench_sim import grid_show; "
            "from showctl.sim import simulate; simulate(grid_show(100), duration_s=0.2, "
            "kernel='numba'); print(time.perf_counter() - t, time.process_time() - c)")
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("empty_cache", "warm_cache"):
            res = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                 capture_output=True, text=True)
            wall, cpu = (float(v) for v in res.stdout.split()[-2:])
            out[f"{label}_wall_s"] = wall
            out[f"{label}_cpu_s"] = cpu
    out["compile_wall_s"] = out["empty_cache_wall_s"] - out["warm_cache_wall_s"]
    out["compile_cpu_s"] = out["empty_cache_cpu_s"] - out["warm_cache_cpu_s"]
    return out


def barrier_figures(apf: dict[str, float], bar: dict[str, float], n: int, prefix: str = ""
                    ) -> dict[str, float]:
    """The barrier loop beside the APF-only loop measured in the same run (wall and process
    CPU time); ``prefix`` names the filter (``""`` numpy, ``"compiled_"``)."""
    return {
        f"{prefix}barrier_loop_s_per_step": bar["s_per_step"],
        f"{prefix}barrier_loop_cpu_s_per_step": bar["cpu_s_per_step"],
        f"{prefix}barrier_loop_drone_steps_per_s": n / bar["s_per_step"],
        f"{prefix}barrier_over_apf_time_ratio": bar["s_per_step"] / apf["s_per_step"],
        f"{prefix}barrier_filter_s_per_drone_step": (bar["s_per_step"] - apf["s_per_step"]) / n,
        f"{prefix}barrier_filter_cpu_s_per_drone_step": (
            (bar["cpu_s_per_step"] - apf["cpu_s_per_step"]) / n),
        "apf_s_per_drone_step": apf["s_per_step"] / n,
        "apf_cpu_s_per_drone_step": apf["cpu_s_per_step"] / n,
        f"{prefix}barrier_braking_drone_ticks_per_step": bar["braking_drone_ticks_per_step"],
    }


def filter_replay(show: Any, steps: int, dt: float, reps: int) -> dict[str, float]:
    """The barrier filter alone: the inputs it gets in ``steps`` ticks of the show's loop,
    replayed through the numpy filter and the compiled one (fresh state each, best of
    ``reps``); wall and thread CPU time per drone-step, and the largest command difference."""
    from showctl.control.safety import BarrierFilter, CompiledBarrierFilter

    rec: list[tuple[Any, ...]] = []

    class Recording(BarrierFilter):
        def filter(self, pos: Any, vel: Any, acc: Any, dt_s: float, fresh: Any = None,
                   age_s: Any = None) -> Any:
            rec.append((pos.copy(), vel.copy(), acc.copy(),
                        None if fresh is None else np.array(fresh)))
            return super().filter(pos, vel, acc, dt_s, fresh=fresh, age_s=age_s)

    resp = response_for_show(show)
    ctrl = controller_from_show(show, dt_s=dt, response=resp)
    ctrl.reference = BlockReference(show.reference, t0_s=0.0, dt_s=dt)
    assert ctrl.safety_filter is not None
    filt = ctrl.safety_filter = Recording(ctrl.safety_filter.params, ctrl.safety_filter.n)
    be = make_plant(show.initial_enu_m, dt_s=dt, response=resp)
    for k in range(steps):
        pos, vel = be.states()
        be.send(ctrl.step(k * dt, pos, vel, dt))
    n = show.n
    out: dict[str, float] = {}
    cmds: dict[str, list[Any]] = {}
    for label, cls in (("numpy", BarrierFilter), ("compiled", CompiledBarrierFilter)):
        walls, cpus = [], []
        for _ in range(reps):
            f = cls(filt.params, n)
            res = []
            t0, c0 = time.perf_counter(), time.thread_time()
            for pos, vel, acc, fr in rec:
                res.append(f.filter(pos, vel, acc, dt, fresh=fr))
            walls.append(time.perf_counter() - t0)
            cpus.append(time.thread_time() - c0)
        cmds[label] = res
        out[f"filter_{label}_s_per_drone_step"] = min(walls) / (steps * n)
        out[f"filter_{label}_cpu_s_per_drone_step"] = min(cpus) / (steps * n)
        out["filter_braking_drone_ticks_per_step"] = f.braking_drone_ticks / steps
        out["filter_turned_drones_last_step"] = float(f.last.turned.sum()) if f.last else 0.0
    out["filter_speedup_wall"] = (out["filter_numpy_s_per_drone_step"]
                                  / out["filter_compiled_s_per_drone_step"])
    out["filter_speedup_cpu"] = (out["filter_numpy_cpu_s_per_drone_step"]
                                 / out["filter_compiled_cpu_s_per_drone_step"])
    out["filter_max_command_difference_m_s2"] = max(
        (float(np.abs(a - b).max()) for a, b in zip(cmds["numpy"], cmds["compiled"],
                                                    strict=True)), default=0.0)
    return out


def crossing_figures(dt: float, reps: int) -> dict[str, Any]:
    """APF vs barrier on the 100-drone random crossing (the whole 40 s show, 2000 steps)."""
    bshow = load_show(os.path.join(SHOWS, "crossing_100_barrier.yaml"))
    raw = dict(bshow.raw)
    raw["controller"] = dict(raw["controller"])
    raw["controller"]["avoidance"] = dict(raw["controller"]["avoidance"], method="apf")
    ashow = load_show_dict(raw, path="crossing_100 (apf)")
    steps = int(round(float(bshow.duration_s) / dt))
    apf = time_loop(ashow, steps, dt, reps)
    bar = time_loop(bshow, steps, dt, reps)
    bar_c = time_loop(bshow, steps, dt, reps, compiled_filter=True)
    sim_b = simulate(bshow, dt_s=dt, record_every=10**9)
    sim_a = simulate(ashow, dt_s=dt, record_every=10**9)
    return {"n": 100, "steps": steps, **barrier_figures(apf, bar, 100),
            **barrier_figures(apf, bar_c, 100, "compiled_"),
            **filter_replay(bshow, steps, dt, reps),
            "apf_min_distance_m": sim_a.metrics.min_inter_drone_distance_m,
            "barrier_min_distance_m": sim_b.metrics.min_inter_drone_distance_m,
            "barrier_final_formation_error_m": sim_b.metrics.final_formation_error_m}


def fit_exponent(ns: list[int], ts: list[float]) -> float:
    x, y = np.log(np.asarray(ns, float)), np.log(np.asarray(ts, float))
    return float(np.polyfit(x, y, 1)[0])


def time_simulate(show: Any, steps: int, dt: float, kernel: str, reps: int
                  ) -> dict[str, float]:
    """Best wall and CPU time per step of ``simulate`` (metrics included, setup excluded)."""
    walls, cpus = [], []
    for _ in range(reps):
        sim = simulate(show, dt_s=dt, duration_s=steps * dt, record_every=10**9,
                       kernel=kernel)
        walls.append(sim.metrics.wall_s / steps)
        # the same loop timed by the thread's CPU clock (what waiting for a core leaves out)
        cpu = simulate(show, dt_s=dt, duration_s=steps * dt, record_every=10**9,
                       kernel=kernel, clock=time.thread_time)
        cpus.append(cpu.metrics.wall_s / steps)
    return {"s_per_step": min(walls), "cpu_s_per_step": min(cpus),
            "min_distance_m": sim.metrics.min_inter_drone_distance_m or math.nan}


def growth_series(sizes: list[int], dt: float) -> dict[str, Any]:
    """Compiled ``simulate`` time per step against N on the grid show with a ring graph.

    A ring because the gains' verification of a 3D knn graph (a shift-invert eigensolver)
    takes minutes at 100,000 drones; the loop's work per drone is the same kind. The time per
    step is differential, ``(wall(S) - wall(S0)) / (S - S0)``, so the first tick (run by the
    Python reference: KD-trees, the first pair lists) is left out, as it is paid once.
    """
    from showctl.show import load_show_dict as from_dict

    out: list[dict[str, float]] = []
    for n in sizes:
        base = grid_show(n)
        raw = dict(base.raw)
        raw["graph"] = {"kind": "ring"}
        show = from_dict(raw, path=f"<bench ring {n}>")
        s0, s1 = 5, 5 + max(10, min(200, int(2e6 / n)))
        w, c = [], []
        for st in (s0, s1):
            best, best_cpu = math.inf, math.inf
            for _ in range(2 if n <= 10000 else 1):
                sim = simulate(show, dt_s=dt, duration_s=st * dt, record_every=10**9,
                               kernel="numba")
                best = min(best, sim.metrics.wall_s)
                sim = simulate(show, dt_s=dt, duration_s=st * dt, record_every=10**9,
                               kernel="numba", clock=time.thread_time)
                best_cpu = min(best_cpu, sim.metrics.wall_s)
            w.append(best)
            c.append(best_cpu)
        # a noisy machine can make the difference meaningless: NaN then, not a number
        per = (w[1] - w[0]) / (s1 - s0) if w[1] > w[0] else math.nan
        per_cpu = (c[1] - c[0]) / (s1 - s0) if c[1] > c[0] else math.nan
        out.append({"n": n, "steps": s1 - s0, "s_per_step": per,
                    "drone_steps_per_s": n / per, "cpu_s_per_step": per_cpu,
                    "cpu_drone_steps_per_s": n / per_cpu})
        print(dumps_json({"progress_growth": n}), file=sys.stderr)
    return {
        "graph": "ring", "rows": out,
        "growth_exponent_wall": _fit_finite(out, "s_per_step"),
        "growth_exponent_cpu": _fit_finite(out, "cpu_s_per_step"),
        "target_max": 1.1,
    }


def _fit_finite(rows: list[dict[str, float]], key: str) -> float:
    ok = [r for r in rows if math.isfinite(r[key])]
    if len(ok) < 2:
        return math.nan
    return fit_exponent([int(r["n"]) for r in ok], [r[key] for r in ok])


def ten_minute_show(quick: bool) -> dict[str, Any]:
    """bench_preflight's 1000-drone 10-minute show at 50 Hz: kernels whole, numpy 1 minute."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_preflight import grid_show as preflight_show

    show = preflight_show(5 if quick else 10, 600.0)
    dur = 60.0 if quick else 600.0
    simulate(show, dt_s=0.02, duration_s=0.2, kernel="numba")  # load the compiled kernels
    load_before = list(os.getloadavg())
    fast = min((simulate(show, dt_s=0.02, duration_s=dur, record_every=10**9, kernel="numba")
                for _ in range(2)), key=lambda r: r.metrics.wall_s)
    cpu_fast = min(simulate(show, dt_s=0.02, duration_s=dur, record_every=10**9,
                            kernel="numba", clock=time.thread_time).metrics.wall_s
                   for _ in range(2))
    base_dur = 6.0 if quick else 60.0
    ref = simulate(show, dt_s=0.02, duration_s=base_dur, record_every=10**9, kernel="numpy")
    cpu_ref = simulate(show, dt_s=0.02, duration_s=base_dur, record_every=10**9,
                       kernel="numpy", clock=time.thread_time).metrics.wall_s
    scale = dur / base_dur
    return {
        "drones": show.n, "duration_s": dur, "dt_s": 0.02,
        "numba_wall_s": fast.metrics.wall_s, "numba_cpu_s": cpu_fast,
        "numpy_wall_s_estimated": ref.metrics.wall_s * scale,
        "numpy_measured_duration_s": base_dur,
        "numpy_cpu_s_estimated": cpu_ref * scale,
        "speedup_wall": ref.metrics.wall_s * scale / fast.metrics.wall_s,
        "speedup_cpu": cpu_ref * scale / cpu_fast,
        "target_s": 2.0, "meets_target": fast.metrics.wall_s < 2.0,
        "meets_target_cpu": cpu_fast < 2.0, "repeats": 2,
        "load_average_before_after": [load_before, list(os.getloadavg())],
        "min_distance_m": fast.metrics.min_inter_drone_distance_m,
        "collisions": fast.metrics.collisions,
    }


def barrier_only(dt: float) -> None:
    """``--barrier``: the barrier rows of :func:`main` alone (N = 1000, 200 steps, and the
    crossing), with the machine's load."""
    simulate(grid_show(100), dt_s=dt, duration_s=0.2, kernel="numba")  # load the kernels
    n, st = 1000, 200
    loop = time_loop(grid_show(n), st, dt, 2)
    bshow = grid_show(n, method="barrier")
    bar = time_loop(bshow, st, dt, 1)
    bar_c = time_loop(bshow, st, dt, 1, compiled_filter=True)
    row = {"n": n, "steps": st, **barrier_figures(loop, bar, n),
           **barrier_figures(loop, bar_c, n, "compiled_"), **filter_replay(bshow, st, dt, 2)}
    print(dumps_json({"benchmark": "bench_sim --barrier", "python": platform.python_version(),
                      "numpy": np.__version__, "cpu_count": os.cpu_count(),
                      "load_average_1_5_15_min": list(os.getloadavg()), "grid_1000": row,
                      "crossing_100": crossing_figures(dt, 1),
                      "load_average_after": list(os.getloadavg())}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and sizes (smoke run)")
    ap.add_argument("--barrier", action="store_true",
                    help="only the barrier figures (N = 1000 and the 100-drone crossing)")
    ap.add_argument("--ten-minute", action="store_true",
                    help="only the 10-minute 1000-drone show and the first run's compilation")
    args = ap.parse_args()
    from showctl.kernel import numba_available

    if not numba_available():
        raise SystemExit("bench_sim: numba is not installed (pip install numba)")
    dt = 0.02
    if args.barrier:
        barrier_only(dt)
        return
    if args.ten_minute:
        print(dumps_json({"benchmark": "bench_sim --ten-minute",
                          "python": platform.python_version(), "numpy": np.__version__,
                          "cpu_count": os.cpu_count(),
                          "ten_minute_show": ten_minute_show(args.quick),
                          "first_run": compile_figures(),
                          "load_average_after": list(os.getloadavg())}))
        return
    sizes = [100, 1000, 3000] if args.quick else [100, 1000, 2000, 5000, 10000]
    budget = 2e5 if args.quick else 2e6  # drone-steps per size
    steps = 200
    warm = grid_show(100)
    simulate(warm, dt_s=dt, duration_s=0.2, kernel="numba")  # load the compiled kernels
    rows = []
    for n in sizes:
        show = grid_show(n)
        # Every size flies the same window of its show, t in [0, 4 s) (the grid still compact,
        # the avoidance term active).
        st = steps
        reps = int(max(1, min(20, budget / (n * st))))
        fast = time_simulate(show, st, dt, "numba", reps)
        row: dict[str, Any] = {
            "n": n, "steps": st, "reps": reps,
            "simulate_numba_drone_steps_per_s": n / fast["s_per_step"],
            "simulate_numba_s_per_step": fast["s_per_step"],
            "simulate_numba_cpu_s_per_step": fast["cpu_s_per_step"],
            "simulate_numba_cpu_drone_steps_per_s": n / fast["cpu_s_per_step"],
            "min_distance_m": fast["min_distance_m"],
        }
        if n <= 5000:
            ref = time_simulate(show, st, dt, "numpy", max(1, reps // 4))
            row |= {
                "simulate_numpy_drone_steps_per_s": n / ref["s_per_step"],
                "simulate_numpy_s_per_step": ref["s_per_step"],
                "simulate_numpy_cpu_s_per_step": ref["cpu_s_per_step"],
                "simulate_numba_over_numpy_speedup": ref["s_per_step"] / fast["s_per_step"],
                "simulate_numba_over_numpy_speedup_cpu": (
                    ref["cpu_s_per_step"] / fast["cpu_s_per_step"]),
                "min_distance_numpy_m": ref["min_distance_m"],
            }
        mem_steps = 20
        row["peak_traced_memory_bytes"] = peak_memory(show, mem_steps, dt)
        row["peak_traced_memory_bytes_per_drone"] = row["peak_traced_memory_bytes"] / n
        row["kernel_scratch_bytes_per_drone"] = kernel_scratch_per_drone(show)
        if n <= 5000:
            loop = time_loop(show, st, dt, max(1, reps // 4))
            row |= {
                "loop_drone_steps_per_s": n / loop["s_per_step"],
                "loop_s_per_step": loop["s_per_step"],
                "pairs_in_range_per_step": loop["pairs_in_range_per_step"],
                "pair_list_rebuilds_per_run": loop["pair_list_rebuilds_per_run"],
            }
            if n <= 1000:
                dsteps = int(min(st, max(20, 2e7 / (n * n))))
                dense = time_dense(show, dsteps, dt)
                row["dense_drone_steps_per_s"] = n / dense["s_per_step"]
            bshow = grid_show(n, method="barrier")
            bar = time_loop(bshow, st, dt, max(1, reps // 8))
            bar_c = time_loop(bshow, st, dt, max(1, reps // 8), compiled_filter=True)
            row |= barrier_figures(loop, bar, n) | barrier_figures(loop, bar_c, n, "compiled_")
            if n == 1000:
                row |= filter_replay(bshow, st, dt, 2)
        rows.append(row)
        print(dumps_json({"progress": n}), file=sys.stderr)
    big = [r for r in rows if r["n"] >= 1000]
    r1000 = next(r for r in rows if r["n"] == 1000)
    out: dict[str, Any] = {
        "benchmark": "bench_sim",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "processor": platform.processor(),
        "dt_s": dt,
        "load_average_1_5_15_min": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
        "rows": rows,
        "simulate_numba_drone_steps_per_s_at_1000": r1000["simulate_numba_drone_steps_per_s"],
        "simulate_numpy_drone_steps_per_s_at_1000": r1000["simulate_numpy_drone_steps_per_s"],
        "simulate_speedup_at_1000": r1000["simulate_numba_over_numpy_speedup"],
        "simulate_numba_cpu_drone_steps_per_s_at_1000": (
            r1000["simulate_numba_cpu_drone_steps_per_s"]),
        "simulate_speedup_cpu_at_1000": r1000["simulate_numba_over_numpy_speedup_cpu"],
        "target_simulate_drone_steps_per_s_at_1000": 1e7,
        "target_speedup_at_1000": 10.0,
        "growth_exponent_simulate_numba_knn": fit_exponent(
            [r["n"] for r in big], [r["simulate_numba_s_per_step"] for r in big]),
        "growth_exponent_sizes_knn": [r["n"] for r in big],
        "growth_exponent_memory_knn": fit_exponent(
            [r["n"] for r in big], [r["peak_traced_memory_bytes"] for r in big]),
    }
    out["meets_speed_target_at_1000"] = (
        out["simulate_numba_drone_steps_per_s_at_1000"] >= 1e7
        and out["simulate_speedup_at_1000"] >= 10.0)
    out["growth"] = growth_series([1000, 3000, 10000] if args.quick else
                                  [1000, 3000, 10000, 30000, 100000], dt)
    # judged on CPU time: wall time on a shared machine measures the other users too
    out["meets_growth_target"] = out["growth"]["growth_exponent_cpu"] <= 1.1
    out["ten_minute_show"] = ten_minute_show(args.quick)
    out["crossing_100"] = crossing_figures(dt, 1 if args.quick else 2)
    out["first_run"] = compile_figures()
    print(dumps_json(out))


if __name__ == "__main__":
    main()
