"""Benchmark: N emulated vehicles in one process.

``--mode fly`` (default, N = 1000): the load ``showctl fly`` puts on the emulator: the streams fly
asks for (LOCAL_POSITION_NED at 20 Hz, GLOBAL_POSITION_INT 2, EXTENDED_SYS_STATE 2, HEARTBEAT,
SYS_STATUS, GPS_RAW_INT 1, HOME_POSITION 0.5; the rest off) and one SET_POSITION_TARGET_LOCAL_NED
per vehicle at 20 Hz in, on shared show networks of 250, every vehicle armed in OFFBOARD and
flying. Two measurements, each with the batched path (``Emulator.batching``) and its baseline,
the per-message pymavlink path, in the same run:

* ``driven``: the emulator's own loop work (reads, physics at 100 Hz, telemetry, sends over real
  loopback sockets) stepped through ``sim_s`` of sim time as fast as it goes; ``cpu_s_per_sim_s``
  is the emulator thread's CPU time per simulated second (< 1: real time fits on one core),
  independent of what else the machine runs.
* ``realtime``: the emulator's thread against a ground-station process that streams the
  setpoints and counts what arrives, for ``--duration`` wall seconds: sim/wall, the process's
  CPU fraction and the message rates.

``--mode ground`` is the older benchmark: N vehicles (default 500) on the ground sending
LOCAL_POSITION_NED at 10 Hz and HEARTBEAT at 1 Hz, on two networks, real time.

    python benchmarks/bench_sitl.py [--mode fly] [--vehicles 1000] [--duration 20] [--sim-s 10]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import socket
import time
from typing import Any

import numpy as np

from sitl import Emulator, EmulatorConfig, free_udp_ports

_LPN, _HB = 32, 0


def _bind_all(ports: list[int]) -> list[socket.socket]:
    """Non-blocking loopback UDP sockets bound to ``ports`` (large receive buffers)."""
    socks = []
    for p in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        s.bind(("127.0.0.1", p))
        s.setblocking(False)
        socks.append(s)
    return socks


def _receiver(ports: list[int], duration_s: float, out: Any, ready: Any) -> None:
    """Child process: count the datagrams arriving on ``ports`` per message id."""
    import selectors

    sel = selectors.DefaultSelector()
    for s in _bind_all(ports):
        sel.register(s, selectors.EVENT_READ)
    ready.set()
    counts = {"LOCAL_POSITION_NED": 0, "HEARTBEAT": 0, "other": 0}
    t_first = None
    end = time.monotonic() + duration_s + 5.0
    warm = None
    while time.monotonic() < end:
        for key, _ in sel.select(0.1):
            sock = key.fileobj
            while True:
                try:
                    data = sock.recv(2048)  # type: ignore[union-attr]
                except BlockingIOError:
                    break
                now = time.monotonic()
                if t_first is None:
                    t_first = now
                    warm = now + 2.0  # count after a 2 s warm-up
                    end = warm + duration_s
                if warm is None or now < warm:
                    continue
                if len(data) >= 10 and data[0] == 0xFD:
                    msg_id = data[7] | (data[8] << 8) | (data[9] << 16)
                    key_name = (
                        "LOCAL_POSITION_NED"
                        if msg_id == _LPN
                        else "HEARTBEAT"
                        if msg_id == _HB
                        else "other"
                    )
                    counts[key_name] += 1
    out.put(counts)


FLY_STREAMS = {
    "LOCAL_POSITION_NED": 20.0, "GLOBAL_POSITION_INT": 2.0, "GPS_RAW_INT": 1.0,
    "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 2.0, "HOME_POSITION": 0.5, "HEARTBEAT": 1.0,
    "BATTERY_STATUS": 0.0, "ATTITUDE": 0.0, "ATTITUDE_QUATERNION": 0.0, "GPS_GLOBAL_ORIGIN": 0.0,
    "ALTITUDE": 0.0, "VFR_HUD": 0.0, "TIMESYNC": 0.0, "SYSTEM_TIME": 0.0,
}
"""What ``showctl fly`` asks each vehicle for at 20 Hz (its autopilot object's requests)."""


def _fly_frames(n_per: int, flavor: str) -> dict[str, list[bytes]]:
    """Packed ground-station frames for sysids 1..n_per: setpoints (full state, 5 m up, type_mask
    3072 as fly streams), the mode change to OFFBOARD / GUIDED, ARM, and a GCS HEARTBEAT."""
    from pymavlink.dialects.v20 import ardupilotmega as mav

    from showctl.link import messages as msgs

    packer = mav.MAVLink(None, srcSystem=msgs.GCS_SYSID, srcComponent=msgs.GCS_COMPID)

    def pk(m: Any) -> bytes:
        b = bytes(m.pack(packer))
        packer.seq = (packer.seq + 1) & 0xFF
        return b

    ids = range(1, n_per + 1)
    if flavor == "px4":
        mode = [pk(msgs.set_mode(s, 6, 0)) for s in ids]
    else:
        mode = [pk(msgs.set_mode(s, 4, 0)) for s in ids]
    return {
        "setpoint": [
            pk(msgs.position_target_local_ned(
                s, pos_ned_m=(0.5, 0.5, -5.0), vel_ned_m_s=(0.1, 0.0, 0.0),
                accel_ned_m_s2=(0.0, 0.0, 0.0), type_mask=3072))
            for s in ids
        ],
        "mode": mode,
        "arm": [pk(msgs.arm(s)) for s in ids],
        "takeoff": [pk(msgs.command_long(s, 22, [0, 0, 0, 0, 0, 0, 5.0])) for s in ids],
        "heartbeat": [pk(msgs.gcs_heartbeat())],
    }


def _fly_config(n: int, flavor: str, base: int) -> EmulatorConfig:
    return EmulatorConfig(
        n_vehicles=n, flavor=flavor, shared_port=base, networks=max(1, -(-n // 250)),
        stream_hz=dict(FLY_STREAMS), truth_hz=0.0, gps_fix_delay_s=0.5, ekf_ready_delay_s=0.5,
    )


def driven(n: int, flavor: str, sim_s: float, batching: bool) -> dict[str, Any]:
    """Step the emulator's loop work through ``sim_s`` of flight under fly's load (see the
    module doc); CPU time is the emulator's work only, not the driver's."""
    from sitl import loop

    networks = max(1, -(-n // 250))
    base = free_udp_ports(networks)[0]
    gcs = _bind_all([base + k for k in range(networks)])
    emu = Emulator(_fly_config(n, flavor, base))
    emu.batching = batching
    emu._open_links()
    frames = _fly_frames(-(-n // networks), flavor)
    dt = emu.dt_s
    received = 0
    cpu = 0.0
    t_measure = 8.0
    steps = int(round((t_measure + sim_s) / dt))
    cpu0_t = None
    msgs0 = 0
    links = emu.links
    for step in range(steps):
        t = step * dt
        sends: list[bytes] = []
        if step % 5 == 0:  # 20 Hz
            sends += frames["setpoint"]
        if step % 100 == 0:
            sends += frames["heartbeat"]
        if flavor == "px4" and abs(t - 2.0) < dt / 2:
            sends += frames["mode"]
        if abs(t - 2.5) < dt / 2:
            if flavor != "px4":
                sends += frames["mode"]
            sends += frames["arm"]
        if flavor != "px4" and abs(t - 3.0) < dt / 2:
            sends += frames["takeoff"]
        if sends:
            for link, g in zip(links, gcs, strict=True):
                dest = link.sock.getsockname()  # type: ignore[union-attr]
                for f in sends:
                    g.sendto(f, dest)
        if abs(t - t_measure) < dt / 2:
            cpu0_t, msgs0 = cpu, int(emu.stats["msgs_out"])
            flying0 = int(np.sum(emu.fleet.armed & ~emu.fleet.ground))
        c0 = time.thread_time()
        for link in links:
            emu._on_readable(link, link.sock)
        with emu.lock:
            loop.physics_step(emu, dt)
            emu.telemetry.run(emu, emu.t)
        for link in links:
            link.flush()
        cpu += time.thread_time() - c0
        for g in gcs:
            while True:
                try:
                    g.recv(4096)
                    received += 1
                except BlockingIOError:
                    break
    fleet = emu.fleet
    result = {
        "batching": batching,
        "sim_s": sim_s,
        "cpu_s_per_sim_s": round((cpu - (cpu0_t or 0.0)) / sim_s, 4),
        "sent_msgs_per_sim_s": round((emu.stats["msgs_out"] - msgs0) / sim_s, 1),
        "setpoints_in_per_sim_s": n * 20,
        "flying_at_start": flying0,
        "flying_at_end": int(np.sum(fleet.armed & ~fleet.ground)),
        "mean_alt_m": round(float(np.mean(fleet.kin.pos_enu_m[:, 2])), 2),
    }
    for link in links:
        link.close()
    for g in gcs:
        g.close()
    return result


def _gcs_process(ports: list[int], flavor: str, n_per: int, duration_s: float, out: Any,
                 ready: Any) -> None:
    """Child process: fly's ground-station traffic (setpoints at 20 Hz, OFFBOARD, ARM) on
    ``ports``; counts what arrives per message id after a warm-up."""
    frames = _fly_frames(n_per, flavor)
    socks = _bind_all(ports)
    ready.set()
    addrs: list[Any] = [None] * len(socks)
    counts = {"LOCAL_POSITION_NED": 0, "other": 0}
    t0 = time.monotonic()
    warm = t0 + 8.0
    end = warm + duration_s
    nxt = t0
    nhb = t0
    stage = 0
    while time.monotonic() < end:
        now = time.monotonic()
        for k, s in enumerate(socks):
            while True:
                try:
                    data, addr = s.recvfrom(4096)
                except BlockingIOError:
                    break
                addrs[k] = addr
                if now >= warm and len(data) >= 10:
                    mid = data[7] | (data[8] << 8) | (data[9] << 16)
                    counts["LOCAL_POSITION_NED" if mid == _LPN else "other"] += 1
        if now >= nxt:
            nxt += 0.05
            extra: list[bytes] = []
            if stage == 0 and now - t0 > 2.0:
                extra, stage = frames["mode"], 1
            elif stage == 1 and now - t0 > 2.5:
                extra, stage = frames["arm"], 2
            elif stage == 2 and now - t0 > 3.0:
                extra, stage = (frames["takeoff"] if flavor != "px4" else []), 3
            if now >= nhb:
                extra = extra + frames["heartbeat"]
                nhb = now + 1.0
            for k, s in enumerate(socks):
                if addrs[k] is None:
                    continue
                for f in frames["setpoint"] + extra:
                    try:
                        s.sendto(f, addrs[k])
                    except BlockingIOError:
                        pass
        time.sleep(0.001)
    out.put(counts)


def realtime(n: int, flavor: str, duration_s: float, batching: bool) -> dict[str, Any]:
    """The emulator's thread in real time against :func:`_gcs_process` (see the module doc)."""
    networks = max(1, -(-n // 250))
    base = free_udp_ports(networks)[0]
    q: mp.Queue = mp.Queue()  # type: ignore[type-arg]
    ready = mp.Event()
    rx = mp.Process(target=_gcs_process, args=(
        [base + k for k in range(networks)], flavor, -(-n // networks), duration_s, q, ready))
    rx.start()
    ready.wait(10)
    emu = Emulator(_fly_config(n, flavor, base))
    emu.batching = batching
    emu.start()
    time.sleep(8.0)  # boot, OFFBOARD, arm, climb (matches the ground station's warm-up)
    emu.stats["worst_lag_s"] = 0.0
    out0, in0, sim0 = emu.stats["msgs_out"], emu.stats["msgs_in"], emu.sim_time()
    cpu0, wall0 = time.process_time(), time.monotonic()
    time.sleep(duration_s)
    cpu1, wall1 = time.process_time(), time.monotonic()
    out1, in1, sim1 = emu.stats["msgs_out"], emu.stats["msgs_in"], emu.sim_time()
    worst = emu.stats["worst_lag_s"]
    flying = int(np.sum(emu.fleet.armed & ~emu.fleet.ground))
    emu.stop()
    counts = q.get(timeout=60)
    rx.join(10)
    wall = wall1 - wall0
    return {
        "batching": batching,
        "wall_s": round(wall, 2),
        "sim_over_wall": round((sim1 - sim0) / wall, 4),
        "cpu_fraction": round((cpu1 - cpu0) / wall, 4),
        "cpu_s_per_sim_s": round((cpu1 - cpu0) / max(sim1 - sim0, 1e-9), 4),
        "worst_tick_lag_ms": round(worst * 1000, 1),
        "flying": flying,
        "sent_msgs_per_s": round((out1 - out0) / wall, 1),
        "setpoints_in_per_s": round((in1 - in0) / wall, 1),
        "received_local_position_ned_hz_per_vehicle": round(
            counts["LOCAL_POSITION_NED"] / duration_s / n, 3),
        "received_other_per_s": round(counts["other"] / duration_s, 1),
    }


def fly_mode(ns: argparse.Namespace) -> None:
    n = ns.vehicles or 1000
    load = os.getloadavg()
    out: dict[str, Any] = {
        "benchmark": "sitl", "mode": "fly", "vehicles": n, "flavor": ns.flavor,
        "networks": max(1, -(-n // 250)), "cores": os.cpu_count(),
        "load_average_1min_at_start": round(load[0], 2),
        "target": {"cpu_s_per_sim_s_max": 1.0, "local_position_ned_hz": 20.0},
    }
    out["driven"] = {
        "batched": driven(n, ns.flavor, ns.sim_s, True),
        "baseline_per_message": driven(n, ns.flavor, ns.sim_s, False),
    }
    d = out["driven"]
    out["driven"]["speedup"] = round(
        d["baseline_per_message"]["cpu_s_per_sim_s"] / max(d["batched"]["cpu_s_per_sim_s"], 1e-9),
        2)
    if ns.duration > 0:
        out["realtime"] = {"batched": realtime(n, ns.flavor, ns.duration, True)}
        if not ns.skip_realtime_baseline:
            out["realtime"]["baseline_per_message"] = realtime(n, ns.flavor, ns.duration, False)
    out["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out, indent=2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", default="fly", choices=["fly", "ground"])
    ap.add_argument("--vehicles", type=int, default=0, help="default 1000 (fly), 500 (ground)")
    ap.add_argument("--duration", type=float, default=20.0, help="measured wall seconds")
    ap.add_argument("--sim-s", type=float, default=10.0, help="driven: measured sim seconds")
    ap.add_argument("--skip-realtime-baseline", action="store_true")
    ap.add_argument("--flavor", default="px4", choices=["px4", "ardupilot"])
    ns = ap.parse_args()
    if ns.mode == "fly":
        fly_mode(ns)
        return
    n = ns.vehicles or 500
    networks = max(1, -(-n // 250))
    base = free_udp_ports(networks)[0]
    streams = {
        name: 0.0
        for name in (
            "SYS_STATUS",
            "EXTENDED_SYS_STATE",
            "BATTERY_STATUS",
            "GPS_RAW_INT",
            "GLOBAL_POSITION_INT",
            "ATTITUDE",
            "ATTITUDE_QUATERNION",
            "HOME_POSITION",
            "GPS_GLOBAL_ORIGIN",
            "ALTITUDE",
            "VFR_HUD",
            "TIMESYNC",
            "SYSTEM_TIME",
        )
    }
    streams.update({"LOCAL_POSITION_NED": 10.0, "HEARTBEAT": 1.0})
    cfg = EmulatorConfig(
        n_vehicles=n,
        flavor=ns.flavor,
        shared_port=base,
        networks=networks,
        stream_hz=streams,
        truth_hz=0.0,
        gps_fix_delay_s=0.5,
        ekf_ready_delay_s=0.5,
    )
    q: mp.Queue = mp.Queue()  # type: ignore[type-arg]
    ready = mp.Event()
    rx = mp.Process(
        target=_receiver, args=([base + k for k in range(networks)], ns.duration, q, ready)
    )
    rx.start()
    ready.wait(10)
    emu = Emulator(cfg)
    emu.start()
    time.sleep(2.0)  # warm-up (matches the receiver's)
    emu.stats["worst_lag_s"] = 0.0
    out0, ticks0 = emu.stats["msgs_out"], emu.stats["ticks"]
    lpn0 = emu.msgs_out_by_type.get("LOCAL_POSITION_NED", 0)
    hb0 = emu.msgs_out_by_type.get("HEARTBEAT", 0)
    t_sim0 = emu.sim_time()
    cpu0, wall0 = time.process_time(), time.monotonic()
    time.sleep(ns.duration)
    cpu1, wall1 = time.process_time(), time.monotonic()
    t_sim1 = emu.sim_time()
    out1, ticks1 = emu.stats["msgs_out"], emu.stats["ticks"]
    lpn1 = emu.msgs_out_by_type.get("LOCAL_POSITION_NED", 0)
    hb1 = emu.msgs_out_by_type.get("HEARTBEAT", 0)
    worst = emu.stats["worst_lag_s"]
    emu.stop()
    counts = q.get(timeout=30)
    rx.join(10)
    wall = wall1 - wall0
    result = {
        "vehicles": n,
        "flavor": ns.flavor,
        "networks": networks,
        "duration_s": round(wall, 3),
        "sim_over_wall": round((t_sim1 - t_sim0) / wall, 4),
        "cpu_fraction": round((cpu1 - cpu0) / wall, 4),
        "worst_tick_lag_ms": round(worst * 1000, 2),
        "loop_ticks_hz": round((ticks1 - ticks0) / wall, 1),
        "sent_msgs_per_s": round((out1 - out0) / wall, 1),
        "sent_local_position_ned_hz_per_vehicle": round((lpn1 - lpn0) / wall / n, 3),
        "sent_heartbeat_hz_per_vehicle": round((hb1 - hb0) / wall / n, 3),
        "received_local_position_ned_hz_per_vehicle": round(
            counts["LOCAL_POSITION_NED"] / ns.duration / n, 3
        ),
        "received_heartbeat_hz_per_vehicle": round(counts["HEARTBEAT"] / ns.duration / n, 3),
        "target": {"local_position_ned_hz": 10.0, "heartbeat_hz": 1.0, "cpu_fraction_max": 1.0},
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
