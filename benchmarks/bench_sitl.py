"""Benchmark: N emulated vehicles in one process in real time (default 500), each sending
LOCAL_POSITION_NED at 10 Hz and HEARTBEAT at 1 Hz (other streams off), on two shared show
networks (250 sysids each). A separate receiver process counts what arrives.

Prints one JSON object: achieved message rates (sent and received), the emulator process's CPU
fraction (process CPU time / wall time; 1.0 = one full core), the worst loop tick lag and the
physics step rate achieved.

    python benchmarks/bench_sitl.py [--vehicles 500] [--duration 20]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import socket
import time
from typing import Any

from sitl import Emulator, EmulatorConfig, free_udp_ports

_LPN, _HB = 32, 0


def _receiver(ports: list[int], duration_s: float, out: Any, ready: Any) -> None:
    """Child process: count the datagrams arriving on ``ports`` per message id."""
    import selectors

    sel = selectors.DefaultSelector()
    socks = []
    for p in ports:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        s.bind(("127.0.0.1", p))
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ)
        socks.append(s)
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--vehicles", type=int, default=500)
    ap.add_argument("--duration", type=float, default=20.0, help="measured seconds")
    ap.add_argument("--flavor", default="px4", choices=["px4", "ardupilot"])
    ns = ap.parse_args()
    n = ns.vehicles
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
