"""The emulator: N vehicles, their links and the loop thread; the Python API.

Frames
------
* **World ENU**: metres about ``EmulatorConfig.home`` (x east, y north, z up, ground z = 0). The
  truth and ``emu.vehicles[i].pos_enu_m`` are in this frame.
* **Local NED** of vehicle i: metres, origin where it booted (its start position), so each
  vehicle's LOCAL_POSITION_NED differs; GLOBAL_POSITION_INT / HOME_POSITION (/ GPS_GLOBAL_ORIGIN)
  give the absolute position.

Time
----
Sim time ``t`` (s since boot) runs ``speedup`` times faster than the wall clock. Physics steps
at ``physics_hz`` sim-Hz; every rate (streams, timeouts, delays of the autopilot logic) is in sim
time; network latency faults are wall-clock.

This module orchestrates; the work is done by :mod:`sitl.loop` (physics tick), :mod:`sitl.dispatch`
(incoming messages), :mod:`sitl.commands`, :mod:`sitl.setpoints`, :mod:`sitl.params`,
:mod:`sitl.telemetry` (what is streamed) and the flavour (:mod:`sitl.flavors`).
"""

from __future__ import annotations

import heapq
import selectors
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import common as mavc

from sitl import dispatch, inbound, loop
from sitl.config import EmulatorConfig, grid_positions
from sitl.faults import FaultModel
from sitl.flavors import Flavor, make_flavor
from sitl.network import Link, TcpServerLink, UdpLink, setup_signing
from sitl.params import ParamTable
from sitl.state import FleetState
from sitl.telemetry import BUILDERS, Telemetry
from sitl.truth import TruthRecorder, write_truth
from sitl.vehicle import VehicleParams
from sitl.wire import Outgoing, out
from sitl.wire import encoder as wire_encoder
from sitl.wire import frames as wire_frames
from sitl.wire import pack as wire_pack

MAX_STEPS_PER_TICK = 200
"""Physics steps one loop tick may run; beyond it sim time slips behind the wall clock, so the
loop still reads its sockets and its stop flag (SIGTERM is prompt at any speedup)."""

STATUSTEXT_CHUNK = 50
"""STATUSTEXT carries 50 bytes; longer texts go out in chunks (``id``, ``chunk_seq``)."""


class VehicleView:
    """Live view of one emulated vehicle (reads the emulator's arrays; for tests and demos)."""

    def __init__(self, emu: Emulator, i: int) -> None:
        self._e = emu
        self.index = i

    @property
    def sysid(self) -> int:
        """MAVLink system id."""
        return int(self._e.sysid[self.index])

    @property
    def pos_enu_m(self) -> np.ndarray:
        """True position, world ENU m."""
        return np.array(self._e.fleet.kin.pos_enu_m[self.index], dtype=float)

    @property
    def vel_enu_m_s(self) -> np.ndarray:
        """True velocity, world ENU m/s."""
        return np.array(self._e.fleet.kin.vel_enu_m_s[self.index], dtype=float)

    @property
    def armed(self) -> bool:
        """Motors armed."""
        return bool(self._e.fleet.armed[self.index])

    @property
    def mode(self) -> str:
        """The flavour's mode name."""
        return self._e.flavor.mode_names[int(self._e.fleet.mode[self.index])]

    @property
    def landed(self) -> bool:
        """On the ground."""
        return bool(self._e.fleet.ground[self.index])

    @property
    def rgb(self) -> tuple[int, int, int]:
        """LED colour."""
        r, g, b = self._e.fleet.rgb[self.index]
        return int(r), int(g), int(b)

    @property
    def battery(self) -> float:
        """Remaining battery fraction."""
        return float(self._e.fleet.battery[self.index])

    @property
    def params(self) -> dict[str, float]:
        """The vehicle's parameters (live dict)."""
        return self._e.params.values[self.index]

    @property
    def rejected_unsigned(self) -> int:
        """Messages ignored for a missing or bad signature on this vehicle's link."""
        link = self._e.link_of[self.index]
        return 0 if link is None else link.rejected

    @property
    def failsafe(self) -> bool:
        """A failsafe is active."""
        return bool(self._e.fleet.failsafe[self.index])

    @property
    def ready_to_arm(self) -> bool:
        """The autopilot would accept an ARM now."""
        return self._e.flavor.ready_to_arm(self._e, self.index)


class Emulator:
    """N emulated vehicles speaking MAVLink 2 on loopback; runs in a background thread.

    Parameters
    ----------
    cfg
        The configuration (validated here).
    clock
        Wall clock, s (``time.monotonic`` by default; injectable for tests).
    """

    def __init__(self, cfg: EmulatorConfig, clock: Callable[[], float] = time.monotonic) -> None:
        cfg.validate()
        self.cfg = cfg
        self.clock = clock
        n = cfg.n_vehicles
        self.n = n
        self.flavor: Flavor = make_flavor(cfg.flavor)
        self.dialect = self.flavor.dialect
        self.rng = np.random.default_rng(cfg.seed)
        self.faults = FaultModel(cfg.faults, n, self.rng)
        self.vp: VehicleParams = (cfg.vehicle if cfg.vehicle is not None
                                  else self.flavor.vehicle_defaults)
        # --- placement and frames -------------------------------------------------------
        start = cfg.start_positions()
        self.start_enu_m = start
        self.home_geo = (float(cfg.home[0]), float(cfg.home[1]), float(cfg.home[2]))
        lat0, lon0, h0 = self.home_geo
        lat, lon, alt = pymap3d.enu2geodetic(start[:, 0], start[:, 1], start[:, 2], lat0, lon0, h0)
        self.origin_geo = np.stack([lat, lon, alt], axis=1)  # each vehicle's local origin
        # --- ids and networks --------------------------------------------------------
        if cfg.shared_port is not None:
            per = -(-n // cfg.networks)
            self.network = np.arange(n) // per
            self.sysid = (np.arange(n) % per) + 1
        else:
            self.network = np.zeros(n, dtype=int)
            self.sysid = np.arange(n) + 1
        # --- state, parameters, streams --------------------------------------------------
        self.fleet = FleetState.boot(start, self.flavor.mode_index(self.flavor.boot_mode))
        self.params = ParamTable(self.flavor.params, self.flavor.sysid_param, self.sysid,
                                 self.flavor.param_bytewise)
        self.telemetry = Telemetry(n, {**self.flavor.default_streams_hz, **cfg.stream_hz},
                                   set(self.dialect.mavlink_map), self.rng)
        self.senders = []  # one MAVLink sender per vehicle (ids and signing state)
        self.seq_out = np.zeros(n, dtype=np.int64)
        """Each vehicle's outgoing MAVLink sequence number (the next frame's)."""
        for i in range(n):
            m = self.dialect.MAVLink(None, srcSystem=int(self.sysid[i]), srcComponent=1)
            m.robust_parsing = True
            self.senders.append(m)
        # --- runtime ---------------------------------------------------------------------
        self.t = 0.0
        self.t_phys_s = 0.0
        self.dt_s = 1.0 / cfg.physics_hz
        self.lock = threading.RLock()
        self.links: list[Link] = []
        self.link_of: list[Link | None] = [None] * n
        self.truth_rec = TruthRecorder()
        self._next_truth_t = 0.0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._delayed: list[tuple[float, int, Callable[[], None]]] = []
        self._delay_seq = 0
        self._text_id = 0
        self._wall0 = 0.0
        self._sel: selectors.BaseSelector | None = None
        self.stats: dict[str, float] = {
            "msgs_out": 0, "msgs_in": 0, "ticks": 0, "worst_lag_s": 0.0, "bytes_out": 0,
        }
        self.msgs_out_by_type: dict[str, int] = {}
        self.batching = True
        """Pack due LOCAL_POSITION_NED and apply incoming setpoints in batches where the bytes
        and the state come out the same (False: every message through pymavlink and its
        handler, the reference path the benchmark compares against)."""
        self.vehicles = [VehicleView(self, i) for i in range(n)]
        self._build_links()

    # ------------------------------------------------------------------ public API
    @property
    def ports(self) -> list[int]:
        """GCS UDP ports the vehicles send to (empty with TCP)."""
        c = self.cfg
        if c.tcp_base_port is not None:
            return []
        if c.shared_port is not None:
            return [c.shared_port + k for k in range(c.networks)]
        return [c.base_port + i for i in range(self.n)]

    @property
    def tcp_ports(self) -> list[int]:
        """TCP ports the vehicles listen on (ArduPilot TCP mode), else empty."""
        c = self.cfg
        if c.tcp_base_port is None:
            return []
        return [c.tcp_base_port + 10 * i for i in range(self.n)]

    def start(self) -> Emulator:
        """Start the loop thread (returns at once, after the sockets are bound)."""
        if self._thread is not None:
            return self
        self._stop.clear()
        self._open_links()  # bind in the caller's thread: a busy port raises OSError here
        self._wall0 = self.clock()
        self._thread = threading.Thread(target=self._run, name="sitl-emulator", daemon=True)
        self._thread.start()
        self._started.wait(5.0)
        return self

    def stop(self) -> None:
        """Stop the loop, close the sockets and write the truth file if configured."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10.0)
            self._thread = None
        for link in self.links:
            link.close()
        if self.cfg.truth_path:
            write_truth(self.cfg.truth_path, self.truth())
        if self._error is not None:
            err, self._error = self._error, None
            raise RuntimeError(f"emulator loop failed: {err!r}") from err

    def __enter__(self) -> Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        """The loop thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    def sim_time(self) -> float:
        """Current sim time, s."""
        return self.t

    def silence(self, i: int, at_s: float | None = None) -> None:
        """Vehicle ``i``'s radio dies at sim time ``at_s`` (now when None)."""
        self.faults.silent_at_s[i] = self.t if at_s is None else float(at_s)

    def lose_gps(self, i: int, at_s: float | None = None) -> None:
        """Vehicle ``i`` loses GPS at sim time ``at_s`` (now when None)."""
        self.faults.gps_loss_at_s[i] = self.t if at_s is None else float(at_s)

    def fail_battery(self, i: int, at_s: float | None = None) -> None:
        """Vehicle ``i``'s battery goes critical at sim time ``at_s`` (now when None)."""
        self.faults.battery_at_s[i] = self.t if at_s is None else float(at_s)

    def set_wind(self, wind_enu_m_s: Any, gust_m_s: float | None = None) -> None:
        """Change the steady wind (ENU, m/s) and optionally the gust std (m/s) from now on."""
        f = self.faults
        f.wind = np.asarray(wind_enu_m_s, dtype=float).reshape(3)
        if gust_m_s is not None:
            f.cfg = replace(f.cfg, gust_m_s=float(gust_m_s))
        f.has_wind = bool(np.any(f.wind != 0.0) or f.cfg.gust_m_s > 0.0)

    def set_param(self, i: int, name: str, value: float) -> None:
        """Set parameter ``name`` of vehicle ``i`` (as a PARAM_SET would)."""
        try:
            self.params.set(i, name, value)
        except KeyError:
            raise KeyError(f"{self.flavor.name} has no parameter {name!r}") from None

    def set_interval(self, i: int, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 disables, 0 restores the default, > 0 sets (us).

        Returns False when the message id is not one the dialect knows.
        """
        return self.telemetry.set_interval(i, msg_id, interval_us, self.t)

    def truth(self) -> dict[str, Any]:
        """Truth history sampled at ``truth_hz`` (format in :mod:`sitl.truth`); see
        :meth:`snapshot` for the current state."""
        static = {
            "sysid": self.sysid.copy(),
            "network": self.network.copy(),
            "start_enu_m": self.start_enu_m.copy(),
            "home": np.array(self.home_geo),
            "flavor": np.array(self.flavor.name),
        }
        return self.truth_rec.history(static)

    def snapshot(self) -> dict[str, Any]:
        """The current true state (same keys as one truth sample, without the time axis)."""
        with self.lock:
            f = self.fleet
            return {
                "t_s": self.t,
                "pos_enu_m": f.kin.pos_enu_m.copy(),
                "vel_enu_m_s": f.kin.vel_enu_m_s.copy(),
                "armed": f.armed.copy(),
                "mode": [self.flavor.mode_names[m] for m in f.mode],
                "landed": f.ground.copy(),
                "rgb": f.rgb.copy(),
                "battery": f.battery.copy(),
            }

    def wait_until(self, pred: Callable[[], bool], timeout_s: float, poll_s: float = 0.02) -> bool:
        """Wall-clock wait until ``pred()`` is true; returns whether it became true."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if pred():
                return True
            time.sleep(poll_s)
        return bool(pred())

    # ------------------------------------------------------------------ outbox
    def send(self, i: int, msg: Outgoing) -> None:
        """Send ``msg`` from vehicle ``i`` (dropped when silent or lost; delayed by latency)."""
        if self.faults.silent_at_s[i] <= self.t:
            return
        seq = int(self.seq_out[i])
        buf = wire_pack(self.senders[i], msg[0], msg[1], seq)
        self.seq_out[i] = (seq + 1) & 0xFF
        self.stats["msgs_out"] += 1
        if self.faults.lose_down():
            return
        link = self.link_of[i]
        if link is None:
            return
        if self.faults.has_delay:
            self.later(self.faults.delay_s(), lambda: link.send(buf))
        else:
            link.send(buf)

    @property
    def fast_out(self) -> bool:
        """Outgoing frames may be packed in batches: unsigned, no downlink loss or latency (the
        per-message path keeps the fault model's draws in order)."""
        return (self.batching and self.cfg.signing_key is None
                and self.cfg.faults.loss_down <= 0.0 and not self.faults.has_delay)

    def send_batch(self, idx: np.ndarray, rec: np.ndarray, name: str) -> None:
        """Send one message type from the vehicles ``idx`` (unique, none silent): ``rec`` their
        payload records (see :data:`sitl.telemetry.BATCH`); only when :attr:`fast_out`."""
        if len(idx) == 0:
            return
        enc = wire_encoder(self.dialect.mavlink_map[self.telemetry.msg_ids[name]])
        seq = self.seq_out[idx]
        bufs = wire_frames(enc, rec, seq, self.sysid[idx])
        self.seq_out[idx] = (seq + 1) & 0xFF
        self.stats["msgs_out"] += len(bufs)
        self.msgs_out_by_type[name] = self.msgs_out_by_type.get(name, 0) + len(bufs)
        links = self.link_of
        for i, buf in zip(idx.tolist(), bufs, strict=True):
            link = links[i]
            if link is not None:
                link.send(buf)

    def send_named(self, i: int, name: str) -> None:
        """Send the stream message ``name`` of vehicle ``i`` now, if it can be built now."""
        msg = BUILDERS[name](self, i)
        if msg is not None:
            self.send(i, msg)

    def text(self, i: int, severity: int, text: str) -> None:
        """STATUSTEXT; longer than 50 bytes goes out in chunks (``id`` and ``chunk_seq``)."""
        raw = text.encode()
        if len(raw) <= STATUSTEXT_CHUNK:
            self.send(i, out(mavc.MAVLink_statustext_message, severity, raw, 0, 0))
            return
        self._text_id = self._text_id % 65535 + 1
        chunks = [raw[k:k + STATUSTEXT_CHUNK] for k in range(0, len(raw), STATUSTEXT_CHUNK)]
        if len(chunks[-1]) == STATUSTEXT_CHUNK:
            chunks.append(b"")  # a full last chunk needs an empty terminator
        for seq, chunk in enumerate(chunks):
            self.send(i, out(mavc.MAVLink_statustext_message, severity, chunk, self._text_id, seq))

    def ack(self, i: int, command: int, result: int, m: Any) -> None:
        """COMMAND_ACK of ``command`` to the sender of ``m``."""
        self.send(i, out(mavc.MAVLink_command_ack_message, command, result, 0, 0,
                         m.get_srcSystem(), m.get_srcComponent()))

    def later(self, delay_s: float, fn: Callable[[], None]) -> None:
        """Run ``fn`` in the loop thread after ``delay_s`` wall seconds."""
        self._delay_seq += 1
        heapq.heappush(self._delayed, (self.clock() + delay_s, self._delay_seq, fn))

    def record_truth(self, t: float) -> None:
        """Append a truth sample when one is due at sim time ``t``."""
        if self.cfg.truth_hz > 0 and t >= self._next_truth_t:
            self._next_truth_t = t + 1.0 / self.cfg.truth_hz
            f = self.fleet
            self.truth_rec.record(
                t, f.kin.pos_enu_m, f.kin.vel_enu_m_s, f.armed,
                [self.flavor.mode_names[k] for k in f.mode], f.ground, f.rgb, f.battery,
            )

    # ------------------------------------------------------------------ links
    def _build_links(self) -> None:
        c = self.cfg
        for i in range(self.n):
            link_id = int(self.network[i]) if c.shared_port is not None else 0
            setup_signing(self.senders[i], c.signing_key, link_id)
        self._link_specs: list[tuple[str, list[int], int]] = []
        if c.tcp_base_port is not None:
            for i in range(self.n):
                self._link_specs.append(("tcp", [i], c.tcp_base_port + 10 * i))
        elif c.shared_port is not None:
            for k in range(c.networks):
                members = [int(i) for i in np.nonzero(self.network == k)[0]]
                if members:
                    self._link_specs.append(("udp", members, c.shared_port + k))
        else:
            for i in range(self.n):
                self._link_specs.append(("udp", [i], c.base_port + i))

    def _open_links(self) -> None:
        c = self.cfg
        for k, (kind, members, port) in enumerate(self._link_specs):
            parser = self.dialect.MAVLink(None, srcSystem=0, srcComponent=0)
            parser.robust_parsing = True
            setup_signing(parser, c.signing_key, k)
            link: Link
            if kind == "tcp":
                link = TcpServerLink(members, parser, c.host, port)
            else:
                link = UdpLink(members, parser, c.host, port)
            link.by_sysid = {int(self.sysid[i]): i for i in members}
            self.links.append(link)
            for i in members:
                self.link_of[i] = link

    # ------------------------------------------------------------------ loop thread
    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        try:
            for link in self.links:
                for s in link.fileno_list():
                    sel.register(s, selectors.EVENT_READ, link)
            self._sel = sel
            self._started.set()
            dt = 1.0 / self.cfg.physics_hz
            wall_step = max(min(0.01, dt) / max(self.cfg.speedup, 1.0), 0.001)
            next_wake = self.clock()
            self.t_phys_s = 0.0
            while not self._stop.is_set():
                now = self.clock()
                timeout = max(0.0, next_wake - now)
                if self._delayed:
                    timeout = min(timeout, max(0.0, self._delayed[0][0] - now))
                events = sel.select(timeout)
                now = self.clock()
                for key, _ in events:
                    self._on_readable(key.data, key.fileobj)
                self._run_delayed(now)
                if now < next_wake:
                    continue
                lag = now - next_wake
                self.stats["worst_lag_s"] = max(self.stats["worst_lag_s"], lag)
                self.stats["ticks"] += 1
                next_wake += wall_step
                if now - next_wake > 0.5:  # fell far behind (suspended): do not spin to catch up
                    next_wake = now + wall_step
                t_target = (now - self._wall0) * self.cfg.speedup
                with self.lock:
                    steps = 0
                    while self.t_phys_s + dt <= t_target + 1e-12:
                        loop.physics_step(self, dt)
                        steps += 1
                        if steps >= MAX_STEPS_PER_TICK:  # cannot keep up: sim time slips
                            self._wall0 = now - self.t_phys_s / self.cfg.speedup
                            break
                    self.telemetry.run(self, self.t)
                for link in self.links:
                    link.flush()
        except BaseException as exc:  # surfaced by stop()
            self._error = exc
            self._started.set()
        finally:
            sel.close()

    def _run_delayed(self, now: float) -> None:
        while self._delayed and self._delayed[0][0] <= now:
            _, _, fn = heapq.heappop(self._delayed)
            fn()

    def _on_readable(self, link: Link, sock: Any) -> None:
        chunks = link.on_readable(sock)
        if isinstance(link, TcpServerLink):
            self._sync_tcp(link)
        batch = inbound.SetpointBatch() if inbound.usable(self, link) else None
        for data in chunks:
            if batch is not None:
                if batch.take(self, link, data):  # setpoints only: applied together below
                    continue
                batch.flush(self)  # anything else keeps its order after them
            try:
                msgs = link.parser.parse_buffer(data) or []
            except Exception:  # a malformed frame must not kill the vehicle
                continue
            for m in msgs:
                dispatch.receive(self, link, m)
        if batch is not None:
            batch.flush(self)

    def _sync_tcp(self, link: TcpServerLink) -> None:
        sel = self._sel
        if sel is None:
            return
        registered = {k.fileobj for k in sel.get_map().values() if k.data is link}
        wanted = set(link.fileno_list())
        for s in registered - wanted:
            sel.unregister(s)
        for s in wanted - registered:
            sel.register(s, selectors.EVENT_READ, link)


__all__ = ["Emulator", "EmulatorConfig", "VehicleView", "grid_positions"]
