"""Command line: ``python -m sitl --vehicles N --flavor px4|ardupilot ...``.

Bad flags print one ``sitl: error: ...`` line and exit 2; Ctrl-C / SIGTERM stop cleanly (exit 0).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sitl.emulator import Emulator, EmulatorConfig, grid_positions
from sitl.faults import FaultConfig


class CliError(ValueError):
    """A bad command-line value (printed as one line)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> Any:  # one line, no usage dump
        raise CliError(message)


def _floats(text: str, n: int, what: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise CliError(f"{what}: expected {n} comma-separated numbers, got {text!r}") from None
    if len(vals) != n:
        raise CliError(f"{what}: expected {n} comma-separated numbers, got {text!r}")
    return vals


def _index_times(text: str | None, what: str) -> dict[int, float]:
    """``"0@12.5,3@20"`` -> {0: 12.5, 3: 20.0} (vehicle index @ sim time s)."""
    out: dict[int, float] = {}
    if not text:
        return out
    for part in text.split(","):
        try:
            i, t = part.split("@")
            out[int(i)] = float(t)
        except ValueError:
            raise CliError(f"{what}: expected INDEX@SECONDS[,...], got {part!r}") from None
    return out


def load_show_starts(path: str) -> np.ndarray:
    """Start positions ``(N, 3)`` (ENU m) from a show YAML: ``initial`` rows or ``drones[].start``.

    Only what placement needs is read (no show validation: that is showctl's job).
    """
    import yaml

    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise CliError(f"--show: cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise CliError(f"--show: {path}: not valid YAML ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict):
        raise CliError(f"--show: {path}: expected a mapping at the top level")
    rows = None
    if isinstance(doc.get("drones"), list) and doc["drones"] and isinstance(doc["drones"][0], dict):
        try:
            rows = [d["start"] for d in doc["drones"]]
        except KeyError:
            rows = None
    if rows is None and doc.get("initial") is not None:
        rows = doc["initial"]
    if rows is None:
        raise CliError(f"--show: {path}: expected 'initial' rows or 'drones' with 'start'")
    try:
        arr = [list(map(float, r)) for r in rows]
    except (TypeError, ValueError):
        raise CliError(
            f"--show: {path}: start positions must be [x, y] or [x, y, z] numbers"
        ) from None
    if not arr or any(len(r) not in (2, 3) for r in arr):
        raise CliError(f"--show: {path}: start positions must be [x, y] or [x, y, z] rows")
    out = np.zeros((len(arr), 3))
    for k, r in enumerate(arr):
        out[k, : len(r)] = r
    out[:, 2] = 0.0  # vehicles boot on the ground
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (shared with ``showctl sitl``)."""
    ap = _Parser(prog="python -m sitl", description=__doc__)
    a = ap.add_argument
    a("--vehicles", type=int, default=1, help="number of vehicles")
    a("--flavor", choices=["px4", "ardupilot"], default="px4")
    a("--port", type=int, default=14540, help="per-vehicle ports: vehicle i sends to PORT + i")
    a("--shared-port", type=int, default=None, help="all vehicles send to this port (+ network)")
    a("--networks", type=int, default=1, help="networks with --shared-port (<= 250 each)")
    a("--tcp-base", type=int, default=None, help="ArduPilot: TCP servers on TCP_BASE + 10 i")
    a("--host", default="127.0.0.1")
    a("--home", default="47.397742,8.545594,488.0", help="LAT,LON,ALT_M of the world origin")
    a("--spacing", type=float, default=5.0, help="start grid spacing, m")
    a("--show", default=None, help="place vehicles at a show file's initial positions")
    a("--placement-error", type=float, default=0.0, help="random start error (std), m")
    a("--speedup", type=float, default=1.0)
    a("--duration", type=float, default=None, help="stop after this many sim seconds")
    a("--seed", type=int, default=0)
    a("--signing-key", default=None, help="MAVLink 2 signing key, 64 hex digits")
    a("--truth", default=None, help="write the ground truth here at exit (.npz or .csv)")
    a("--gps-fix-delay", type=float, default=None, help="s after boot (realistic by default)")
    a("--ekf-ready-delay", type=float, default=None, help="s after boot (realistic by default)")
    a("--loss", type=float, default=0.0, help="packet loss both ways, 0..1")
    a("--loss-up", type=float, default=None, help="ground->vehicle loss (overrides --loss)")
    a("--loss-down", type=float, default=None, help="vehicle->ground loss (overrides --loss)")
    a("--latency-ms", type=float, default=0.0)
    a("--jitter-ms", type=float, default=0.0)
    a("--silent", default=None, help="INDEX@S,...: vehicle radio dies at sim time S")
    a("--gps-loss", default=None, help="INDEX@S,...: GPS lost at sim time S")
    a("--battery-failsafe", default=None, help="INDEX@S,...: battery critical at sim time S")
    a("--wind", default="0,0,0", help="steady wind E,N,U m/s")
    a("--gust", type=float, default=0.0, help="gust std, m/s")
    a("--pos-noise", type=float, default=0.0, help="reported position noise std, m")
    a("--stream", action="append", default=[], help="NAME=HZ override of an unasked stream")
    a("--quiet", action="store_true", help="no status line")
    return ap


def config_from_args(ns: argparse.Namespace) -> EmulatorConfig:
    """Turn parsed flags into an :class:`EmulatorConfig` (raises :class:`CliError`)."""
    home = _floats(ns.home, 3, "--home")
    if not (-90 <= home[0] <= 90 and -180 <= home[1] <= 180):
        raise CliError(f"--home: latitude/longitude out of range: {ns.home!r}")
    key = None
    if ns.signing_key is not None:
        try:
            key = bytes.fromhex(ns.signing_key)
        except ValueError:
            raise CliError("--signing-key: expected 64 hex digits") from None
        if len(key) != 32:
            raise CliError(
                f"--signing-key: expected 64 hex digits (32 bytes), got {len(key)} bytes"
            )
    n = ns.vehicles
    start = None
    rng = np.random.default_rng(ns.seed)
    if ns.show:
        start = load_show_starts(ns.show)
        if ns.vehicles == 1 and start.shape[0] != 1:
            n = start.shape[0]
        elif start.shape[0] != n:
            raise CliError(f"--show: {ns.show} has {start.shape[0]} drones, --vehicles says {n}")
    if ns.placement_error < 0:
        raise CliError(f"--placement-error: expected >= 0 m, got {ns.placement_error}")
    if ns.placement_error > 0:
        start = grid_positions(n, ns.spacing) if start is None else start
        start = start + np.hstack([rng.normal(0, ns.placement_error, (n, 2)), np.zeros((n, 1))])
    streams: dict[str, float] = {}
    for item in ns.stream:
        name, _, hz = item.partition("=")
        try:
            streams[name.strip().upper()] = float(hz)
        except ValueError:
            raise CliError(f"--stream: expected NAME=HZ, got {item!r}") from None
    wind = _floats(ns.wind, 3, "--wind")
    faults = FaultConfig(
        loss_up=ns.loss if ns.loss_up is None else ns.loss_up,
        loss_down=ns.loss if ns.loss_down is None else ns.loss_down,
        latency_ms=ns.latency_ms,
        jitter_ms=ns.jitter_ms,
        silent_at_s=_index_times(ns.silent, "--silent"),
        gps_loss_at_s=_index_times(ns.gps_loss, "--gps-loss"),
        battery_failsafe_at_s=_index_times(ns.battery_failsafe, "--battery-failsafe"),
        wind_enu_m_s=(wind[0], wind[1], wind[2]),
        gust_m_s=ns.gust,
        pos_noise_m=ns.pos_noise,
    )
    # realistic boot delays by default on the command line (as measured): PX4 fix ~1.5 s and
    # ready ~3-4.5 s; ArduCopter EKF3 uses GPS ~32-41 s after boot
    px4 = ns.flavor == "px4"
    gps = ns.gps_fix_delay if ns.gps_fix_delay is not None else (1.5 if px4 else 11.0)
    ekf = ns.ekf_ready_delay if ns.ekf_ready_delay is not None else (3.5 if px4 else 39.0)
    for name, idx in (("--silent", faults.silent_at_s), ("--gps-loss", faults.gps_loss_at_s),
                      ("--battery-failsafe", faults.battery_failsafe_at_s)):
        bad = [i for i in idx if not 0 <= i < n]
        if bad:
            raise CliError(f"{name}: vehicle index {bad[0]} out of range 0..{n - 1}")
    cfg = EmulatorConfig(
        n_vehicles=n, flavor=ns.flavor, base_port=ns.port, shared_port=ns.shared_port,
        networks=ns.networks, host=ns.host, home=(home[0], home[1], home[2]), start_enu_m=start,
        spacing_m=ns.spacing, speedup=ns.speedup, seed=ns.seed, gps_fix_delay_s=gps,
        ekf_ready_delay_s=ekf, signing_key=key, truth_path=ns.truth,
        tcp_base_port=ns.tcp_base, faults=faults, stream_hz=streams,
    )
    if ns.duration is not None and ns.duration <= 0:
        raise CliError(f"--duration: expected > 0 s, got {ns.duration}")
    if ns.host not in ("127.0.0.1", "localhost", "::1") and not ns.host.startswith("127."):
        raise CliError(f"--host: the emulator serves loopback only, got {ns.host!r}")
    try:
        cfg.validate()
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return cfg


def run(cfg: EmulatorConfig, duration_s: float | None = None, quiet: bool = False,
        stop_event: threading.Event | None = None) -> int:
    """Run until ``duration_s`` sim seconds, Ctrl-C or SIGTERM; returns the exit code."""
    stop = stop_event or threading.Event()

    def _on_signal(signum: int, frame: Any) -> None:
        stop.set()

    old = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, _on_signal)
    emu = Emulator(cfg)
    try:
        emu.start()
        if not quiet:
            where = (f"TCP {emu.tcp_ports[0]}.." if emu.tcp_ports else
                     f"UDP {cfg.host}:{emu.ports[0]}..{emu.ports[-1]}")
            print(f"sitl: {cfg.n_vehicles} {cfg.flavor} vehicle(s) -> {where}, speedup "
                  f"{cfg.speedup:g}", flush=True)
        while not stop.is_set():
            if duration_s is not None and emu.sim_time() >= duration_s:
                break
            if not emu.running:
                break
            stop.wait(0.1)
    finally:
        try:
            emu.stop()
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)
    if not quiet:
        s = emu.stats
        print(f"sitl: stopped at t={emu.sim_time():.1f} s, {int(s['msgs_out'])} messages out, "
              f"{int(s['msgs_in'])} in", flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    try:
        ns = build_parser().parse_args(argv)
        cfg = config_from_args(ns)
    except CliError as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 2
    try:
        return run(cfg, ns.duration, ns.quiet)
    except OSError as exc:
        print(f"sitl: error: {exc.strerror or exc}", file=sys.stderr)
        return 1
    except RuntimeError as exc:
        print(f"sitl: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
