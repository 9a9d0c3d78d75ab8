"""How many vehicles `fly` streams at 20 Hz from one core with loop period p99 < 60 ms.

The emulator (``python -m sitl``) runs as a separate process pinned to another core; fly runs in
this process pinned to one core, against it over loopback UDP, exactly as it flies real vehicles
(discovery, telemetry requests, offsets, arming, takeoff, the show clock, landing). For each N the
show is a grid of N drones (4 m spacing) that expands by 10 % and holds, 10 s of show clock.

Prints one JSON object: per N the loop period p50/p99/max during the show, messages received and
lost, and ``max_vehicles_p99_under_60ms`` for the pymavlink backend (and the MAVSDK backend's
figure for the sizes given with ``--mavsdk-sizes``).

Usage::

    python benchmarks/bench_fly.py [--sizes 50,100,200,250,300] [--flavor px4] [--rate 20]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

SHOW_STREAMS = {
    "LOCAL_POSITION_NED": 20.0, "GLOBAL_POSITION_INT": 2.0, "GPS_RAW_INT": 1.0,
    "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 2.0, "HOME_POSITION": 0.5, "HEARTBEAT": 1.0,
    "BATTERY_STATUS": 0.0, "ATTITUDE": 0.0, "ATTITUDE_QUATERNION": 0.0, "GPS_GLOBAL_ORIGIN": 0.0,
    "ALTITUDE": 0.0, "VFR_HUD": 0.0, "TIMESYNC": 0.0, "SYSTEM_TIME": 0.0,
}
"""``--streams show``: the vehicles boot streaming what fly asks for at 20 Hz (as a show fleet's
autopilots are configured), not stock PX4's ~280 messages/s each (280 000/s at 1000 vehicles)."""


def grid_show_yaml(n: int, spacing_m: float = 4.0, duration_s: float = 10.0) -> str:
    """A show of ``n`` drones on a grid that expands by 10 % over 6 s and holds (20 % takes
    the outer drones of a 1000-drone grid over the 5 m/s limit in the preflight's simulation)."""
    cols = math.ceil(math.sqrt(n))
    k = np.arange(n)
    xy = np.stack([(k % cols) * spacing_m, (k // cols) * spacing_m], axis=1)
    xy -= xy.mean(axis=0)

    def rows(scale: float) -> str:
        return "\n".join(f"        - [{x * scale:.3f}, {y * scale:.3f}, 0]" for x, y in xy)

    return f"""version: 1
name: bench grid {n}
drones: {n}
initial:
{rows(1.0).replace("        - ", "  - ")}
graph: {{kind: knn, k: 6}}
controller:
  gains: auto
  avoidance: {{enabled: true, b: 10, rho_min: 1.5, d: 3.0, delta: 1.0}}
  anchoring: {{enabled: true, k_p: 1.0, pinned: all}}
limits: {{max_speed_m_s: 5, max_accel_m_s2: 3, max_vertical_speed_m_s: 2}}
altitude_m: 5
formations:
  - t: 0
    hold_s: 1
    offsets:
{rows(1.0)}
  - t: 7
    offsets:
{rows(1.1)}
duration_s: {duration_s}
safety:
  min_distance_m: 1.5
  link_loss: {{action: land}}
"""


def _free_block(n: int) -> int:
    from sitl import free_udp_ports

    return free_udp_ports(n)[0]


def run_one(
    n: int,
    *,
    flavor: str,
    rate_hz: float,
    fly_core: int | None,
    emu_core: int | None,
    verbose: bool = False,
    backend: str = "pymavlink",
    profile: str | None = None,
    path: str = "vector",
    streams: str = "stock",
) -> dict[str, Any]:
    """Fly one N-drone show against a separate emulator process; return the figures."""
    from showctl.flight.sequence import Flight, FlyConfig
    from showctl.link.fleet import open_fleet
    from showctl.show import load_show

    tmp = Path(tempfile.mkdtemp(prefix=f"bench_fly_{n}_"))
    show_file = tmp / "show.yaml"
    show_file.write_text(grid_show_yaml(n))
    show = load_show(show_file)
    networks = max(1, math.ceil(n / 250))
    if networks == 1:
        port = _free_block(n)
        emu_args = ["--port", str(port)]
        udp = [f"127.0.0.1:{port}-{port + n - 1}"]
    else:
        port = _free_block(networks)
        emu_args = ["--shared-port", str(port), "--networks", str(networks)]
        udp = [f"127.0.0.1:{port + k}" for k in range(networks)]
    cmd = [
        sys.executable,
        "-m",
        "sitl",
        "--vehicles",
        str(n),
        "--flavor",
        flavor,
        "--show",
        str(show_file),
        "--gps-fix-delay",
        "1",
        "--ekf-ready-delay",
        "2",
        "--quiet",
        *emu_args,
    ]
    if streams == "show":  # the vehicles come up sending what fly asks for, nothing more
        cmd += [f"--stream={name}={hz}" for name, hz in SHOW_STREAMS.items()]
    # our sockets first: the emulator's ephemeral ports could land in the chosen free block
    fleet: Any
    if backend == "mavsdk":
        from showctl.link.mavsdk import open_mavsdk_fleet

        fleet = open_mavsdk_fleet(udp)
    else:
        fleet = open_fleet(udp=udp, flavor="auto")
        set_path(fleet, path)
    emu = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        if emu_core is not None:
            os.sched_setaffinity(emu.pid, {emu_core})
        time.sleep(0.5)
        if emu.poll() is not None:
            err = emu.stderr.read() if emu.stderr else ""
            fleet.close()
            return {"vehicles": n, "outcome": f"emulator failed: {err.strip()}"}
        t_start = time.monotonic()

        class Echo(logging.Handler):
            def emit(self, record: logging.LogRecord) -> None:
                text = record.getMessage()
                print(f"[{time.monotonic() - t_start:7.2f}] {text[:200]}", file=sys.stderr)

        flight_log = logging.getLogger("showctl.flight")
        echo = Echo(logging.INFO)
        if verbose:
            flight_log.addHandler(echo)
        flight_log.propagate = False
        cfg = FlyConfig(rate_hz=rate_hz, yes=True, discover_timeout_s=30.0, land_timeout_s=90.0)
        t0 = time.monotonic()
        cpu0 = time.process_time()
        flight = Flight(show, fleet, cfg)
        prof = None
        breakdown: dict[str, Any] = {}
        if profile:
            import cProfile

            prof = cProfile.Profile()  # the C timer: a Python timer function triples the overhead
        show_cpu = _instrument_show_ticks(flight, prof)
        try:
            flight.run()
            outcome = None
        except Exception as exc:  # noqa: BLE001 - a benchmark reports failures as data
            outcome = f"error: {exc}"
        finally:
            if prof is not None:
                prof.disable()
                if rec_ticks(show_cpu):  # pstats refuses an empty profile
                    prof.dump_stats(f"{profile}.{n}")
                    breakdown = profile_breakdown(f"{profile}.{n}")
            fleet.close()
            flight_log.removeHandler(echo)
        rep: dict[str, Any] = {} if flight.report is None else flight.report.as_dict()
        outcome = outcome or rep.get("outcome")
        wall = time.monotonic() - t0
        cpu = time.process_time() - cpu0
    finally:
        emu.send_signal(signal.SIGINT)
        try:
            emu.wait(15)
        except subprocess.TimeoutExpired:
            emu.kill()
            emu.wait()
        emu_err = emu.stderr.read().strip() if emu.stderr else ""
    return {
        "vehicles": n,
        "networks": networks,
        "emulator_stderr": emu_err[-2000:],
        "outcome": outcome,
        "loop_period_p50_ms": rep.get("loop_period_p50_ms"),
        "loop_period_p99_ms": rep.get("loop_period_p99_ms"),
        "loop_period_max_ms": rep.get("loop_period_max_ms"),
        "loop_work_p50_ms": rep.get("loop_work_p50_ms"),
        "loop_work_p99_ms": rep.get("loop_work_p99_ms"),
        "fly_cpu_fraction_whole_run": cpu / wall if wall > 0 else None,
        **show_cpu.figures(),
        "max_position_age_s": rep.get("max_position_age_s"),
        "messages_received": rep.get("messages_received"),
        "messages_lost": rep.get("messages_lost"),
        "collisions": rep.get("collisions"),
        "final_formation_error_m": rep.get("final_formation_error_m"),
        "wall_s": wall,
        "load_average_1min_at_end": round(os.getloadavg()[0], 2),
        "profile_show_ticks": breakdown,
    }


_AREAS = (
    ("link receive (Fleet.poll)", "link/fleet.py", ("poll",)),
    ("show-frame states (Fleet.show_states)", "link/fleet.py", ("show_states",)),
    ("setpoints framed and sent", "link/connection.py", ("send_records",)),
    ("commands sent one by one", "link/connection.py", ("send",)),
    ("law, barrier, commanded state", "flight/show_loop.py",
     ("full_state_setpoints", "show_setpoints")),
    ("log row", "flight/sequence.py", ("_log",)),
)  # fmt: skip
"""Areas of fly's show tick: (name, file, functions whose cumulative time is the area's). The
setpoints' framing and sending inside the 1 Hz GCS HEARTBEAT of ``poll`` counts in both."""


def profile_breakdown(prof: Any, top: int = 12) -> dict[str, Any]:
    """Where fly's show ticks went (cProfile): each area's share of ``Flight._show_tick``'s
    cumulative time (:data:`_AREAS`; ``rest``: the phase machine, observations, geofence,
    numpy glue) and the functions with the most own time."""
    import pstats

    st = pstats.Stats(prof)
    stats = st.stats  # type: ignore[attr-defined]
    total = sum(ct for (f, _l, name), (_c, _n, _t, ct, _) in stats.items()
                if name == "_show_tick" and f.endswith("flight/sequence.py")) or 1.0  # fmt: skip
    areas: dict[str, float] = {}
    for area, file, names in _AREAS:
        areas[area] = sum(ct for (f, _l, name), (_c, _n, _t, ct, _) in stats.items()
                          if name in names and f.endswith(file))  # fmt: skip
    areas["rest"] = max(total - sum(areas.values()), 0.0)
    rows = [(f"{f.split('showctl/')[-1].split('site-packages/')[-1]}:{line}({name})", tt, ct)
            for (f, line, name), (_c, _n, tt, ct, _) in stats.items()]  # fmt: skip
    rows.sort(key=lambda r: -r[1])
    return {
        "show_tick_total_s": round(total, 3),
        "share_by_area": {a: round(t / total, 3) for a, t in areas.items()},
        "top_own_time": [
            {"where": w, "own_s": round(tt, 3), "cumulative_s": round(ct, 3),
             "share": round(tt / total, 3)} for w, tt, ct in rows[:top]
        ],
    }  # fmt: skip


def rec_ticks(rec: _ShowCpu) -> int:
    """Show ticks recorded so far."""
    return len(rec.tick_cpu_s)


class _ShowCpu:
    """CPU time (this process) of fly's show ticks and over the show's wall span."""

    def __init__(self) -> None:
        self.tick_cpu_s: list[float] = []
        self.first: tuple[float, float] | None = None
        self.last: tuple[float, float] | None = None

    def figures(self) -> dict[str, Any]:
        if not self.tick_cpu_s or self.first is None or self.last is None:
            return {"show_ticks": 0}
        ticks = np.array(self.tick_cpu_s)
        wall = self.last[0] - self.first[0]
        return {
            "show_ticks": len(ticks),
            "show_tick_cpu_p50_ms": round(float(np.percentile(ticks, 50)) * 1e3, 2),
            "show_tick_cpu_p99_ms": round(float(np.percentile(ticks, 99)) * 1e3, 2),
            "show_tick_cpu_worst_ms": {  # tick index -> CPU ms: periodic work or backlog
                int(k): round(float(ticks[k]) * 1e3, 1) for k in np.argsort(ticks)[-8:][::-1]
            },
            "fly_cpu_fraction_during_show": (
                round((self.last[1] - self.first[1]) / wall, 4) if wall > 0 else None
            ),
        }


def _instrument_show_ticks(flight: Any, prof: Any = None) -> _ShowCpu:
    """Wrap ``flight._show_tick`` to time each show tick in process CPU time (and profile the
    show ticks only with ``prof``, a ``cProfile.Profile``)."""
    rec = _ShowCpu()
    inner = flight._show_tick

    def timed(now: float) -> None:
        c0 = time.process_time()
        if rec.first is None:
            rec.first = (time.monotonic(), c0)
        if prof is not None:
            prof.enable()
            inner(now)
            prof.disable()
        else:
            inner(now)
        c1 = time.process_time()
        rec.tick_cpu_s.append(c1 - c0)
        rec.last = (time.monotonic(), c1)

    flight._show_tick = timed
    return rec


PATHS = ("vector", "packet", "object")
"""The link layer's receive/send paths: ``vector`` (many datagrams per call, checked and decoded
as arrays), ``packet`` (one ``recvfrom`` per datagram, the telemetry decoded with ``struct``: the
previous path, the baseline) and ``object`` (pymavlink objects per message)."""


def set_path(fleet: Any, path: str) -> None:
    """Put every network of ``fleet`` on one of :data:`PATHS`."""
    for net in fleet.networks:
        net.batching = path != "object"
        net.vector = path == "vector"


def link_driven(n: int, ticks: int, path: str, flavor: str = "px4") -> dict[str, Any]:
    """fly's link layer at ``n`` vehicles, stepped: per 50 ms tick the emulator (in this thread,
    not counted) runs its 5 physics steps and telemetry, then fly's side (counted, thread CPU):
    :meth:`Fleet.poll` reads and decodes everything that arrived, ``show_states`` and one
    full-state setpoint per vehicle (:meth:`Fleet.send_full_state`, which the emulator reads in
    the next tick). ``path``: one of :data:`PATHS`."""
    from showctl.link.fleet import open_fleet
    from sitl import Emulator, EmulatorConfig, free_udp_ports, loop

    networks = max(1, math.ceil(n / 250))
    port = free_udp_ports(networks)[0]
    fleet = open_fleet(udp=[f"127.0.0.1:{port + k}" for k in range(networks)], flavor="auto")
    set_path(fleet, path)
    emu = Emulator(EmulatorConfig(
        n_vehicles=n, flavor=flavor, shared_port=port, networks=networks,
        stream_hz=dict(SHOW_STREAMS), truth_hz=0.0, gps_fix_delay_s=0.5, ekf_ready_delay_s=0.5,
    ))  # fmt: skip
    emu._open_links()
    dt = emu.dt_s

    def emulator_tick() -> None:
        for link in emu.links:
            emu._on_readable(link, link.sock)
        with emu.lock:
            for _ in range(5):
                loop.physics_step(emu, dt)
                emu.telemetry.run(emu, emu.t)
        for link in emu.links:
            link.flush()

    for tick in range(60):  # 3 s: boot, every vehicle heard
        emulator_tick()
        fleet._last_hb_sent = -np.inf if tick % 20 == 0 else np.inf
        fleet.poll(0.0)
    keys = fleet.keys()
    cpu: list[float] = []
    parts: dict[str, list[float]] = {"poll": [], "states": [], "send": []}
    received0 = fleet.messages_received()
    z = np.zeros((len(keys), 3))
    pos = np.tile([0.0, 0.0, -5.0], (len(keys), 1))
    for tick in range(ticks):
        emulator_tick()
        if tick % 20 == 0:  # the GCS HEARTBEAT at 1 Hz of sim time (the emulator's clock)
            fleet._last_hb_sent = -np.inf
        else:
            fleet._last_hb_sent = np.inf
        c0 = time.thread_time()
        fleet.poll(0.0)
        c1 = time.thread_time()
        fleet.show_states(keys, 0.0)
        c2 = time.thread_time()
        fleet.send_full_state(keys, pos, z, z)
        c3 = time.thread_time()
        cpu.append(c3 - c0)
        for name, dt in zip(parts, (c1 - c0, c2 - c1, c3 - c2), strict=True):
            parts[name].append(dt)
    received = fleet.messages_received() - received0
    for link in emu.links:
        link.close()
    fleet.close()
    a = np.array(cpu)
    return {
        "path": path,
        "vehicles": n,
        "heard": len(keys),
        "ticks": ticks,
        "received_per_tick": round(received / ticks, 1),
        "sent_per_tick": len(keys),
        "link_cpu_per_tick_p50_ms": round(float(np.percentile(a, 50)) * 1e3, 3),
        "link_cpu_per_tick_p99_ms": round(float(np.percentile(a, 99)) * 1e3, 3),
        "link_cpu_fraction_at_20_hz": round(float(a.mean()) * 20.0, 4),
        "cpu_per_tick_p50_ms_by_part": {
            k: round(float(np.percentile(v, 50)) * 1e3, 3) for k, v in parts.items()
        },
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def _best(results: list[dict[str, Any]], limit_ms: float) -> int:
    """Largest N that completed with loop period p99 under ``limit_ms``."""
    ok = [
        r["vehicles"]
        for r in results
        if r.get("outcome") == "completed"
        and r.get("loop_period_p99_ms") is not None
        and r["loop_period_p99_ms"] < limit_ms
    ]
    return max(ok) if ok else 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="50,100,200,250,300")
    ap.add_argument("--flavor", default="px4", choices=["px4", "ardupilot"])
    ap.add_argument("--rate", type=float, default=20.0)
    ap.add_argument("--p99-limit-ms", type=float, default=60.0)
    ap.add_argument("--verbose", action="store_true", help="print fly's progress to stderr")
    ap.add_argument("--profile", default=None, help="write fly's cProfile stats to PROFILE.N")
    ap.add_argument(
        "--streams", default="stock", choices=["stock", "show"],
        help="what the vehicles stream unasked: stock PX4/ArduCopter, or only fly's set (show)",
    )  # fmt: skip
    ap.add_argument(
        "--baseline", action="store_true",
        help="also fly each size on the per-packet path (Network.vector off: the previous path)",
    )  # fmt: skip
    ap.add_argument("--path", default="vector", choices=PATHS, help="the link path to fly")
    ap.add_argument(
        "--mavsdk-sizes",
        default="",
        help="also fly these sizes with --backend mavsdk (PX4), e.g. 50,100",
    )
    ap.add_argument(
        "--link-sizes", default="",
        help="also measure fly's link layer stepped (poll, states, setpoints) at these sizes",
    )  # fmt: skip
    args = ap.parse_args()
    link_runs = []
    for n in (int(x) for x in args.link_sizes.split(",") if x):
        link_runs.append({path: link_driven(n, 200, path) for path in PATHS})
        print(json.dumps(link_runs[-1]), file=sys.stderr)
    cores = sorted(os.sched_getaffinity(0))
    fly_core = cores[0]
    emu_core = cores[1] if len(cores) > 1 else None
    os.sched_setaffinity(0, {fly_core})
    results: list[dict[str, Any]] = []
    baseline_results: list[dict[str, Any]] = []
    for n in (int(x) for x in args.sizes.split(",") if x):
        for path in ("vector", "packet") if args.baseline else (args.path,):
            batching = path == "vector"
            r = run_one(
                n,
                flavor=args.flavor,
                rate_hz=args.rate,
                fly_core=fly_core,
                emu_core=emu_core,
                verbose=args.verbose,
                profile=args.profile,
                streams=args.streams,
                path=path,
            )
            (results if batching or not args.baseline else baseline_results).append(r)
            print(json.dumps({"baseline": not batching, **r}), file=sys.stderr)
    mv_results = []
    for n in (int(x) for x in args.mavsdk_sizes.split(",") if x):
        r = run_one(
            n,
            flavor="px4",
            rate_hz=args.rate,
            fly_core=fly_core,
            emu_core=emu_core,
            verbose=args.verbose,
            backend="mavsdk",
        )
        mv_results.append(r)
        print(json.dumps({"backend": "mavsdk", **r}), file=sys.stderr)
    work_ok = [
        r["vehicles"]
        for r in results
        if r.get("loop_work_p99_ms") is not None
        and r["loop_work_p99_ms"] < args.p99_limit_ms - 1e3 / args.rate + 50.0
    ]
    def summary(r: dict[str, Any] | None) -> dict[str, Any] | None:
        if r is None:
            return None
        keys = ("vehicles", "outcome", "loop_period_p50_ms", "loop_period_p99_ms",
                "show_tick_cpu_p50_ms", "show_tick_cpu_p99_ms", "fly_cpu_fraction_during_show",
                "messages_lost", "load_average_1min_at_end")  # fmt: skip
        out = {k: r.get(k) for k in keys}
        if r.get("profile_show_ticks"):
            out["share_by_area"] = r["profile_show_ticks"]["share_by_area"]
        return out

    largest = max(results, key=lambda r: r["vehicles"], default=None)
    base = [b for b in baseline_results if largest and b["vehicles"] == largest["vehicles"]]
    out = {
        "benchmark": "fly",
        "figures": {
            "vector_path": summary(largest),
            "baseline_packet_path_same_run": summary(base[0] if base else None),
            "link_layer_stepped": link_runs,
        },
        "backend": "pymavlink",
        "flavor": args.flavor,
        "rate_hz": args.rate,
        "fly_core": fly_core,
        "emulator_core": emu_core,
        "p99_limit_ms": args.p99_limit_ms,
        "max_vehicles_p99_under_60ms": _best(results, args.p99_limit_ms),
        "note": "loop_work is fly's own compute per tick (poll, control, send, log); the end-to-"
        "end period also carries scheduling jitter from the machine and the emulator process",
        "max_vehicles_work_p99_under_60ms": max(work_ok) if work_ok else 0,
        "mavsdk_max_vehicles_p99_under_60ms": _best(mv_results, args.p99_limit_ms),
        "streams": args.streams,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "baseline_packet_path_max_vehicles_p99_under_60ms": _best(
            baseline_results, args.p99_limit_ms
        ),
        "baseline_previous_maximum": {"vehicles_p99_under_60ms": 150, "source": "session 2"},
        "link_driven": link_runs,
        "mavsdk_runs": mv_results,
        "runs": results,
        "baseline_runs": baseline_results,
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
