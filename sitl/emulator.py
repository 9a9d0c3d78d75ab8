"""The multi-vehicle emulator: configuration, the loop thread, MAVLink handling, Python API.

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
"""

from __future__ import annotations

import heapq
import math
import selectors
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import common as mavc

from sitl.faults import FaultConfig, FaultModel
from sitl.flavors import Behaviour, Flavor, PX4Flavor, make_flavor
from sitl.network import Link, TcpServerLink, UdpLink, setup_signing
from sitl.truth import TruthRecorder, write_truth
from sitl.vehicle import Command, VehicleParams, VehicleState, on_ground, step
from sitl.wire import pack as wire_pack

MAV_RESULT = mavc  # MAV_RESULT_* constants live in the dialect module
_MAX_PER_NETWORK = 250
_STREAM_NAMES = (
    "HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "BATTERY_STATUS", "GPS_RAW_INT",
    "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "ATTITUDE_QUATERNION",
    "HOME_POSITION", "GPS_GLOBAL_ORIGIN", "ALTITUDE", "VFR_HUD", "TIMESYNC", "SYSTEM_TIME",
)
_EPOCH_2015_S = 1420070400


@dataclass
class EmulatorConfig:
    """Everything an emulator run needs.

    Attributes
    ----------
    n_vehicles
        Number of vehicles (sysid i + 1 per network).
    flavor
        ``"px4"`` or ``"ardupilot"``.
    base_port
        Per-vehicle mode: vehicle i sends to UDP ``host:(base_port + i)``.
    shared_port
        Show-network mode: all vehicles of network k send to ``shared_port + k`` (one socket
        per network, routing by target_system).
    networks
        Number of networks in shared-port mode (vehicles split in contiguous blocks; at most 250
        each).
    host
        Loopback address to use.
    home
        ``(lat_deg, lon_deg, alt_m_amsl)`` of the world ENU origin.
    start_enu_m
        ``(N, 3)`` (or ``(N, 2)``) start positions, world ENU m; None: a grid with ``spacing_m``.
    spacing_m
        Grid spacing when no start positions are given, m.
    speedup
        Sim time per wall time.
    seed
        Seed of every random draw (faults, stream phases).
    gps_fix_delay_s
        Sim time after boot when GPS gets its 3D fix, s.
    ekf_ready_delay_s
        Sim time after boot when the estimator is ready to arm, s (ArduPilot: EKF3 uses GPS;
        PX4: health checks pass). Arming needs both the fix and this.
    signing_key
        32-byte MAVLink 2 signing key, or None.
    truth_path
        Where to write the truth history at ``stop()`` (``.npz`` or ``.csv``), or None.
    tcp_base_port
        ArduPilot flavour: listen as TCP servers on ``host:(tcp_base_port + 10 i)`` instead of
        UDP.
    faults
        Faults to inject.
    vehicle
        Dynamics limits and loop constants. None: the flavour's defaults, and the limits then
        follow the flavour's parameters live (PX4 MPC_XY_VEL_MAX, MPC_ACC_HOR_MAX, ...;
        ArduPilot WPNAV_SPEED, WPNAV_ACCEL, ...), so a PARAM_SET changes them.
    stream_hz
        Overrides of the flavour's default unasked stream rates ``{message name: Hz}`` (0
        disables).
    physics_hz
        Physics rate, sim Hz.
    truth_hz
        Truth sampling rate, sim Hz (0: no history, snapshots only).
    battery_endurance_s
        Flight time from full to empty battery, s.
    """

    n_vehicles: int = 1
    flavor: str = "px4"
    base_port: int = 14540
    shared_port: int | None = None
    networks: int = 1
    host: str = "127.0.0.1"
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)
    start_enu_m: Any = None
    spacing_m: float = 5.0
    speedup: float = 1.0
    seed: int = 0
    gps_fix_delay_s: float = 1.0
    ekf_ready_delay_s: float = 2.0
    signing_key: bytes | None = None
    truth_path: str | None = None
    tcp_base_port: int | None = None
    faults: FaultConfig = field(default_factory=FaultConfig)
    vehicle: VehicleParams | None = None
    stream_hz: dict[str, float] = field(default_factory=dict)
    physics_hz: float = 100.0
    truth_hz: float = 10.0
    battery_endurance_s: float = 900.0

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad field."""
        if self.n_vehicles < 1:
            raise ValueError(f"n_vehicles: expected >= 1, got {self.n_vehicles}")
        make_flavor(self.flavor)
        if self.networks < 1:
            raise ValueError(f"networks: expected >= 1, got {self.networks}")
        per_net = -(-self.n_vehicles // self.networks)
        if self.shared_port is not None and per_net > _MAX_PER_NETWORK:
            raise ValueError(
                f"networks: {self.n_vehicles} vehicles need at least "
                f"{-(-self.n_vehicles // _MAX_PER_NETWORK)} networks (250 sysids each), "
                f"got {self.networks}"
            )
        if self.shared_port is None and self.n_vehicles > _MAX_PER_NETWORK:
            raise ValueError(
                f"n_vehicles: per-vehicle ports give sysids 1..250, got {self.n_vehicles} "
                "vehicles (use shared_port with networks)"
            )
        if self.tcp_base_port is not None and self.flavor != "ardupilot":
            raise ValueError("tcp_base_port: only the ardupilot flavour listens on TCP")
        if self.speedup <= 0:
            raise ValueError(f"speedup: expected > 0, got {self.speedup}")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError(f"signing_key: expected 32 bytes, got {len(self.signing_key)}")
        if self.physics_hz <= 0:
            raise ValueError(f"physics_hz: expected > 0, got {self.physics_hz}")
        for name, hz in self.stream_hz.items():
            if name not in _STREAM_NAMES:
                raise ValueError(f"stream_hz: unknown message {name!r}; known: {_STREAM_NAMES}")
            if hz < 0:
                raise ValueError(f"stream_hz.{name}: expected >= 0 Hz, got {hz}")
        self.faults.validate()


def _m(cls: type, *args: Any) -> tuple[type, tuple[Any, ...]]:
    """An outgoing message as (pymavlink class, constructor arguments), packed by sitl.wire."""
    return cls, args


def grid_positions(n: int, spacing_m: float) -> np.ndarray:
    """``(n, 3)`` start grid (ENU, z = 0): rows of ``ceil(sqrt(n))`` along east, then north."""
    cols = max(1, math.ceil(math.sqrt(n)))
    k = np.arange(n)
    return np.stack([(k % cols) * spacing_m, (k // cols) * spacing_m, np.zeros(n)], axis=1)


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
        return self._e.state.pos_enu_m[self.index].copy()

    @property
    def vel_enu_m_s(self) -> np.ndarray:
        """True velocity, world ENU m/s."""
        return self._e.state.vel_enu_m_s[self.index].copy()

    @property
    def armed(self) -> bool:
        """Motors armed."""
        return bool(self._e.armed[self.index])

    @property
    def mode(self) -> str:
        """The flavour's mode name."""
        return self._e.flavor.mode_names[int(self._e.mode[self.index])]

    @property
    def landed(self) -> bool:
        """On the ground."""
        return bool(self._e.ground[self.index])

    @property
    def rgb(self) -> tuple[int, int, int]:
        """LED colour."""
        r, g, b = self._e.rgb[self.index]
        return int(r), int(g), int(b)

    @property
    def battery(self) -> float:
        """Remaining battery fraction."""
        return float(self._e.battery[self.index])

    @property
    def params(self) -> dict[str, float]:
        """The vehicle's parameters (live dict)."""
        return self._e.params[self.index]

    @property
    def rejected_unsigned(self) -> int:
        """Messages ignored for a missing or bad signature on this vehicle's link."""
        return self._e.link_of[self.index].rejected

    @property
    def failsafe(self) -> bool:
        """A failsafe is active."""
        return bool(self._e.failsafe[self.index])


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
        self.px4 = isinstance(self.flavor, PX4Flavor)
        self.dialect = self.flavor.dialect
        self.rng = np.random.default_rng(cfg.seed)
        self.faults = FaultModel(cfg.faults, n, self.rng)
        self.vp = cfg.vehicle if cfg.vehicle is not None else self.flavor.vehicle_defaults
        # --- placement and frames -------------------------------------------------------
        if cfg.start_enu_m is None:
            start = grid_positions(n, cfg.spacing_m)
        else:
            start = np.asarray(cfg.start_enu_m, dtype=float)
            if start.ndim != 2 or start.shape[0] != n or start.shape[1] not in (2, 3):
                raise ValueError(
                    f"start_enu_m: expected ({n}, 2) or ({n}, 3) positions, got {start.shape}"
                )
            if start.shape[1] == 2:
                start = np.hstack([start, np.zeros((n, 1))])
            start = start.copy()
            start[:, 2] = np.maximum(start[:, 2], 0.0)
        self.start_enu_m = start
        self.home_geo = tuple(float(x) for x in cfg.home)
        lat0, lon0, h0 = self.home_geo
        lat, lon, alt = pymap3d.enu2geodetic(start[:, 0], start[:, 1], start[:, 2], lat0, lon0, h0)
        self.origin_geo = np.stack([lat, lon, alt], axis=1)  # each vehicle's local origin
        self.home_enu_m = start.copy()  # home (RTL target), reset at arming
        # --- ids and networks --------------------------------------------------------
        if cfg.shared_port is not None:
            per = -(-n // cfg.networks)
            self.network = np.arange(n) // per
            self.sysid = (np.arange(n) % per) + 1
        else:
            self.network = np.zeros(n, dtype=int)
            self.sysid = np.arange(n) + 1
        # --- state arrays ---------------------------------------------------------------
        self.state = VehicleState.at_rest(start)
        self.acc_enu = np.zeros((n, 3))
        self.yaw_rad = np.zeros(n)  # NED yaw from north
        self.yaw_sp = np.zeros(n)
        self.armed = np.zeros(n, dtype=bool)
        self.mode = np.full(n, self.flavor.mode_index(self.flavor.boot_mode), dtype=np.int64)
        self.user_mode = self.mode.copy()
        self.failsafe = np.zeros(n, dtype=bool)
        self.ground = np.ones(n, dtype=bool)
        self.landed_state = np.full(n, mavc.MAV_LANDED_STATE_ON_GROUND, dtype=np.int64)
        self.has_flown = np.zeros(n, dtype=bool)
        self.armed_t = np.zeros(n)
        self.ground_t = np.zeros(n)  # sim time spent on the ground while armed (resets)
        self.hold_pos = start.copy()
        self.braking = np.zeros(n, dtype=bool)
        self.takeoff_active = np.zeros(n, dtype=bool)
        self.takeoff_alt = np.zeros(n)
        self.takeoff_t0 = np.zeros(n)
        self.rtl_phase = np.zeros(n, dtype=np.int64)
        self.rtl_alt = np.zeros(n)
        self.ramp_t0 = np.full(n, np.inf)  # PX4 takeoff ramp start (inf: not ramping)
        self.land_detect_t = np.zeros(n)  # PX4 land detector: time in a landed-looking state
        # setpoints (world ENU)
        self.sp_pos = np.zeros((n, 3))
        self.sp_vel = np.zeros((n, 3))
        self.sp_acc = np.zeros((n, 3))
        self.sp_use_pos = np.zeros((n, 3), dtype=bool)
        self.sp_use_vel = np.zeros((n, 3), dtype=bool)
        self.sp_use_acc = np.zeros((n, 3), dtype=bool)
        self.sp_valid = np.zeros(n, dtype=bool)
        self.sp_timed = np.zeros(n, dtype=bool)  # ArduPilot: vel/accel setpoints time out
        self.last_sp_t = np.full(n, -np.inf)
        self.stream_start_t = np.full(n, np.inf)
        self.rgb = np.zeros((n, 3), dtype=np.uint8)
        self.battery = np.ones(n)
        self.gps_ok = np.zeros(n, dtype=bool)
        self.ekf_ok = np.zeros(n, dtype=bool)
        self.batt_fs_done = np.zeros(n, dtype=bool)
        self.gps_fs_done = np.zeros(n, dtype=bool)
        self.prearm_next_t = np.full(n, 30.0)
        self.last_gcs_t = np.full(n, -np.inf)
        # parameters
        self.params: list[dict[str, float]] = []
        for i in range(n):
            p = {k: float(v) for k, (v, _) in self.flavor.params.items()}
            p[self.flavor.sysid_param] = float(self.sysid[i])
            self.params.append(p)
        self.param_names = list(self.flavor.params)
        # streams
        self.stream_names = list(_STREAM_NAMES)
        self.stream_default = np.full(len(_STREAM_NAMES), np.inf)
        for k, name in enumerate(_STREAM_NAMES):
            hz = cfg.stream_hz.get(name, self.flavor.default_streams_hz.get(name, 0.0))
            self.stream_default[k] = 1.0 / hz if hz > 0 else np.inf
        self.interval = np.tile(self.stream_default, (n, 1))
        phase = self.rng.random((n, len(_STREAM_NAMES)))
        self.next_due = np.where(
            np.isfinite(self.interval), phase * np.minimum(self.interval, 1.0), np.inf
        )
        self._msg_ids = {
            name: getattr(mavc, f"MAVLINK_MSG_ID_{name}") for name in _STREAM_NAMES
        }
        self._stream_of_id = {v: k for k, v in enumerate(self._msg_ids.values())}
        # MAVLink objects: one sender per vehicle
        self.senders = []
        for i in range(n):
            m = self.dialect.MAVLink(None, srcSystem=int(self.sysid[i]), srcComponent=1)
            m.robust_parsing = True
            self.senders.append(m)
        # --- runtime ---------------------------------------------------------------------
        self.t = 0.0
        self.links: list[Link] = []
        self.link_of: list[Any] = [None] * n
        self.truth_rec = TruthRecorder()
        self._next_truth_t = 0.0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._delayed: list[tuple[float, int, Callable[[], None]]] = []
        self._delay_seq = 0
        self._lock = threading.RLock()
        self._geo_cache_t = -1.0
        self._ned_cache_t = -1.0
        self._param_cache: dict[str, tuple[float, np.ndarray]] = {}
        self._ned_pos: list[list[float]] = []
        self._ned_vel: list[list[float]] = []
        self._geo = np.zeros((n, 3))
        self.stats: dict[str, float] = {
            "msgs_out": 0, "msgs_in": 0, "ticks": 0, "worst_lag_s": 0.0, "bytes_out": 0,
        }
        self.msgs_out_by_type: dict[str, int] = {}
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
        hist = self.truth_rec.history(static)
        return hist

    def snapshot(self) -> dict[str, Any]:
        """The current true state (same keys as one truth sample, without the time axis)."""
        with self._lock:
            return {
                "t_s": self.t,
                "pos_enu_m": self.state.pos_enu_m.copy(),
                "vel_enu_m_s": self.state.vel_enu_m_s.copy(),
                "armed": self.armed.copy(),
                "mode": [self.flavor.mode_names[m] for m in self.mode],
                "landed": self.ground.copy(),
                "rgb": self.rgb.copy(),
                "battery": self.battery.copy(),
            }

    def wait_until(self, pred: Callable[[], bool], timeout_s: float, poll_s: float = 0.02) -> bool:
        """Wall-clock wait until ``pred()`` is true; returns whether it became true."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if pred():
                return True
            time.sleep(poll_s)
        return bool(pred())

    # ------------------------------------------------------------------ links
    def _new_parser(self, link_id: int) -> Any:
        m = self.dialect.MAVLink(None, srcSystem=0, srcComponent=0)
        m.robust_parsing = True
        setup_signing(m, self.cfg.signing_key, link_id)
        return m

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
            parser = self._new_parser(k)
            link: Link
            if kind == "tcp":
                link = TcpServerLink(members, parser, c.host, port)
            else:
                link = UdpLink(members, parser, c.host, port)
            link.by_sysid = {int(self.sysid[i]): i for i in members}
            self.links.append(link)
            for i in members:
                self.link_of[i] = link

    # ------------------------------------------------------------------ loop
    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        try:
            for link in self.links:
                for s in link.fileno_list():
                    sel.register(s, selectors.EVENT_READ, link)
            self._sel = sel
            self._started.set()
            dt = 1.0 / self.cfg.physics_hz
            wall_step = min(0.01, dt) / max(self.cfg.speedup, 1.0)
            wall_step = max(wall_step, 0.001)
            next_wake = self.clock()
            self._t_phys = 0.0
            while not self._stop.is_set():
                now = self.clock()
                timeout = max(0.0, next_wake - now)
                if self._delayed:
                    timeout = min(timeout, max(0.0, self._delayed[0][0] - now))
                events = sel.select(timeout)
                now = self.clock()
                for key, _ in events:
                    self._on_readable(key.data, key.fileobj)  # type: ignore[arg-type]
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
                with self._lock:
                    while self._t_phys + dt <= t_target + 1e-12:
                        self._physics_step(dt)
                    self._streams()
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

    def _later(self, delay_s: float, fn: Callable[[], None]) -> None:
        self._delay_seq += 1
        heapq.heappush(self._delayed, (self.clock() + delay_s, self._delay_seq, fn))

    def _on_readable(self, link: Link, sock: Any) -> None:
        chunks = link.on_readable(sock)
        if isinstance(link, TcpServerLink):
            self._sync_tcp(link)
        for data in chunks:
            try:
                msgs = link.parser.parse_buffer(data) or []
            except Exception:  # a malformed frame must not kill the vehicle
                continue
            for m in msgs:
                self._on_message(link, m)

    def _sync_tcp(self, link: TcpServerLink) -> None:
        registered = {k.fileobj for k in self._sel.get_map().values() if k.data is link}
        wanted = set(link.fileno_list())
        for s in registered - wanted:
            self._sel.unregister(s)
        for s in wanted - registered:
            self._sel.register(s, selectors.EVENT_READ, link)

    # ------------------------------------------------------------------ incoming
    def _on_message(self, link: Link, m: Any) -> None:
        mtype = m.get_type()
        if mtype == "BAD_DATA":
            if "signature" in str(getattr(m, "reason", "")).lower():
                link.rejected += 1
            return
        if self.faults.has_delay:
            self._later(self.faults.delay_s(), lambda: self._dispatch(link, m))
        else:
            self._dispatch(link, m)

    def _dispatch(self, link: Link, m: Any) -> None:
        self.stats["msgs_in"] += 1
        target = getattr(m, "target_system", None)
        by_sysid = link.by_sysid
        if target is None or target == 0:
            targets = list(link.vehicles)
        else:
            i = by_sysid.get(int(target))
            if i is None:
                return
            targets = [i]
        comp = getattr(m, "target_component", 0)
        if comp not in (0, 1, None):
            return
        silent = self.faults.silent_at_s
        for i in targets:
            if silent[i] <= self.t or self.faults.lose_up():
                continue
            self.last_gcs_t[i] = self.t
            with self._lock:
                self._handle(i, m)

    def _handle(self, i: int, m: Any) -> None:
        mtype = m.get_type()
        h = _HANDLERS.get(mtype)
        if h is None:
            return
        try:
            h(self, i, m)
        except (ValueError, TypeError, OverflowError, KeyError, IndexError):
            # malformed input (NaN where an integer belongs, odd ids ...): the vehicle refuses
            # it and flies on; a command still gets its answer
            self.stats["bad_input"] = self.stats.get("bad_input", 0) + 1
            if mtype in ("COMMAND_LONG", "COMMAND_INT"):
                self._ack(i, int(m.command), mavc.MAV_RESULT_DENIED, m)

    # ------------------------------------------------------------------ sending
    def _send(self, i: int, msg: Any) -> None:
        if self.faults.silent_at_s[i] <= self.t:
            return
        mav = self.senders[i]
        if isinstance(msg, tuple):
            buf = wire_pack(mav, msg[0], msg[1])
        else:
            buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        self.stats["msgs_out"] += 1
        if self.faults.lose_down():
            return
        link = self.link_of[i]
        if link is None:
            return
        if self.faults.has_delay:
            self._later(self.faults.delay_s(), lambda: link.send(buf))
        else:
            link.send(buf)

    def _text(self, i: int, severity: int, text: str) -> None:
        """STATUSTEXT; longer than 50 bytes goes out in chunks (``id`` and ``chunk_seq``)."""
        raw = text.encode()
        if len(raw) <= 50:
            self._send(i, _m(mavc.MAVLink_statustext_message, severity, raw, 0, 0))
            return
        self._text_id = getattr(self, "_text_id", 0) % 65535 + 1
        chunks = [raw[k:k + 50] for k in range(0, len(raw), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")  # a full last chunk needs an empty terminator
        for seq, chunk in enumerate(chunks):
            self._send(i, _m(mavc.MAVLink_statustext_message, severity, chunk, self._text_id, seq))

    def _ack(self, i: int, command: int, result: int, m: Any) -> None:
        self._send(
            i,
            _m(mavc.MAVLink_command_ack_message,
                command, result, 0, 0, m.get_srcSystem(), m.get_srcComponent()
            ),
        )

    # ------------------------------------------------------------------ physics and logic
    def _physics_step(self, dt: float) -> None:
        t = self._t_phys + dt
        self._t_phys = t
        self.t = t
        self._events(t)
        if self.cfg.vehicle is None and self.flavor.limit_params:
            self.vp = self._live_limits()
        cmd = self._command(t)
        dist = self.faults.wind_accel(self.state.vel_enu_m_s, dt)
        v_old = self.state.vel_enu_m_s
        self.state = step(self.state, cmd, dt, self.vp, dist)
        self.acc_enu = (self.state.vel_enu_m_s - v_old) / dt
        self._yaw_step(dt)
        self._after_step(t, dt)
        if self.cfg.truth_hz > 0 and t >= self._next_truth_t:
            self._next_truth_t = t + 1.0 / self.cfg.truth_hz
            self.truth_rec.record(
                t, self.state.pos_enu_m, self.state.vel_enu_m_s, self.armed,
                [self.flavor.mode_names[k] for k in self.mode], self.ground, self.rgb,
                self.battery,
            )

    def _yaw_step(self, dt: float) -> None:
        err = (self.yaw_sp - self.yaw_rad + np.pi) % (2 * np.pi) - np.pi
        rate = np.deg2rad(90.0)
        self.yaw_rad = self.yaw_rad + np.clip(err, -rate * dt, rate * dt)

    def _p(self, name: str) -> np.ndarray:
        """``(N,)`` values of parameter ``name`` (cached; refreshed on PARAM_SET and every
        0.5 s sim so direct edits of ``vehicles[i].params`` also take effect)."""
        hit = self._param_cache.get(name)
        if hit is None or self.t - hit[0] > 0.5:
            hit = (self.t, np.array([p[name] for p in self.params]))
            self._param_cache[name] = hit
        return hit[1]

    def _live_limits(self) -> VehicleParams:
        """The flavour's default dynamics with the limits read from the parameters."""
        from dataclasses import replace

        fields: dict[str, Any] = {
            f: self._p(name) * scale for f, (name, scale) in self.flavor.limit_params.items()
        }
        return replace(self.flavor.vehicle_defaults, **fields)

    def set_param(self, i: int, name: str, value: float) -> None:
        """Set parameter ``name`` of vehicle ``i`` (as a PARAM_SET would)."""
        if name not in self.params[i]:
            raise KeyError(f"{self.flavor.name} has no parameter {name!r}")
        self.params[i][name] = float(value)
        self._param_cache.pop(name, None)

    def _events(self, t: float) -> None:
        """Boot-time readiness, GPS loss, battery failsafe (cheap checks, vectorised)."""
        c = self.cfg
        fix_now = (t >= c.gps_fix_delay_s) & (self.faults.gps_loss_at_s > t)
        newly_fixed = fix_now & ~self.gps_ok
        lost = self.gps_ok & ~fix_now
        self.gps_ok = fix_now
        ekf_now = fix_now & (t >= max(c.ekf_ready_delay_s, c.gps_fix_delay_s))
        newly_ekf = ekf_now & ~self.ekf_ok
        self.ekf_ok = ekf_now
        if self.px4:
            for i in np.nonzero(newly_fixed)[0]:
                msg = self._msg_origin(int(i))  # PX4 announces its EKF origin once (as traced)
                if msg is not None:
                    self._send(int(i), msg)
        else:
            for i in np.nonzero(newly_fixed)[0]:
                self._text(int(i), mavc.MAV_SEVERITY_INFO, "EKF3 IMU0 origin set")
                self._send_home(int(i))
            for i in np.nonzero(newly_ekf)[0]:
                self._text(int(i), mavc.MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS")
            # "PreArm: ..." every 30 s while disarmed and not ready
            due = (~self.armed) & (t >= self.prearm_next_t)
            if np.any(due):
                for i in np.nonzero(due)[0]:
                    reasons = self._ap_arm_reasons(int(i))
                    if reasons:
                        self._text(int(i), mavc.MAV_SEVERITY_CRITICAL, "PreArm: " + reasons[0])
                self.prearm_next_t[due] = t + 30.0
        for i in np.nonzero(lost & ~self.gps_fs_done)[0]:
            self.gps_fs_done[i] = True
            if self.armed[i] and not self.ground[i]:
                if not self.px4:
                    self._text(int(i), mavc.MAV_SEVERITY_CRITICAL,
                               "EKF Failsafe: changed to LAND Mode")
                self._set_mode(int(i), self._land_mode(), t)
                self.failsafe[i] = True
        batt = (self.faults.battery_at_s <= t) & ~self.batt_fs_done
        for i in np.nonzero(batt)[0]:
            self.batt_fs_done[i] = True
            self.battery[i] = min(self.battery[i], 0.08)
            if not self.px4:
                v = self._voltage()[i]
                self._text(int(i), mavc.MAV_SEVERITY_CRITICAL,
                           f"Battery 1 is critical {v:.2f}V used 3000 mAh")
            if self.armed[i] and not self.ground[i]:
                self._set_mode(int(i), self._land_mode(), t)
                self.failsafe[i] = True

    def _command(self, t: float) -> Command:
        """Build the inner-loop command of every vehicle from its mode (vectorised)."""
        n = self.n
        beh = self.flavor.behaviour_of[self.mode]
        pos = self.state.pos_enu_m
        cmd = Command.hold(n)
        cmd.active = self.armed.copy()
        # default: hold position
        cmd.pos_enu_m[:] = self.hold_pos
        cmd.use_pos[:] = True
        # braking (ArduPilot guided timeout / invalid masks): velocity zero, then hold
        br = self.braking
        if np.any(br):
            cmd.use_pos[br] = False
            cmd.use_vel[br] = True
            cmd.vel_enu_m_s[br] = 0.0
        # setpoint following
        sp = (beh == Behaviour.SETPOINT) & self.sp_valid & ~self.braking & ~self.takeoff_active
        if not self.px4:
            sp &= ~self.ground | self.takeoff_active  # ArduPilot needs a takeoff first
        if np.any(sp):
            cmd.pos_enu_m[sp] = self.sp_pos[sp]
            cmd.vel_enu_m_s[sp] = self.sp_vel[sp]
            cmd.acc_enu_m_s2[sp] = self.sp_acc[sp]
            cmd.use_pos[sp] = self.sp_use_pos[sp]
            cmd.use_vel[sp] = self.sp_use_vel[sp]
            cmd.use_acc[sp] = self.sp_use_acc[sp]
        # takeoff: hold x-y, climb with a ramp
        to = self.takeoff_active & self.armed
        if np.any(to):
            speed, ramp = self._takeoff_speed()
            frac = np.clip((t - self.takeoff_t0[to]) / max(ramp, 1e-6), 0.0, 1.0)
            if self.px4:
                frac = np.ones_like(frac)  # PX4: the generic takeoff ramp below applies
            vz = np.clip(self.vp.kp_pos * (self.takeoff_alt[to] - pos[to, 2]), 0.0, speed * frac)
            cmd.use_pos[to] = [True, True, False]
            cmd.use_vel[to] = [False, False, True]
            cmd.use_acc[to] = False
            cmd.pos_enu_m[to, 0:2] = self.hold_pos[to, 0:2]
            cmd.vel_enu_m_s[to, 2] = vz
        # land (and the landing phase of RTL)
        land = (beh == Behaviour.LAND) | ((beh == Behaviour.RTL) & (self.rtl_phase == 2))
        if np.any(land):
            vz = self._land_speed(pos[land, 2])
            cmd.use_pos[land] = [True, True, False]
            cmd.use_vel[land] = [False, False, True]
            cmd.use_acc[land] = False
            cmd.pos_enu_m[land, 0:2] = self.hold_pos[land, 0:2]
            cmd.vel_enu_m_s[land, 2] = -vz
        rtl = (beh == Behaviour.RTL) & (self.rtl_phase < 2)
        if np.any(rtl):
            cmd.use_acc[rtl] = False
            climb = rtl & (self.rtl_phase == 0)
            cmd.use_pos[climb] = [True, True, False]
            cmd.use_vel[climb] = [False, False, True]
            cmd.pos_enu_m[climb, 0:2] = self.hold_pos[climb, 0:2]
            cmd.vel_enu_m_s[climb, 2] = np.broadcast_to(self.vp.max_speed_up_m_s, (n,))[climb]
            ret = rtl & (self.rtl_phase == 1)
            cmd.use_pos[ret] = True
            cmd.use_vel[ret] = False
            cmd.pos_enu_m[ret, 0:2] = self.home_enu_m[ret, 0:2]
            cmd.pos_enu_m[ret, 2] = self.rtl_alt[ret]
        sink = beh == Behaviour.SINK
        if np.any(sink):
            cmd.use_pos[sink] = False
            cmd.use_acc[sink] = False
            cmd.use_vel[sink] = True
            cmd.vel_enu_m_s[sink] = [0.0, 0.0, -0.6]
        climb = (
            (cmd.use_vel[:, 2] & (cmd.vel_enu_m_s[:, 2] > 0.05))
            | (cmd.use_pos[:, 2] & (cmd.pos_enu_m[:, 2] > pos[:, 2] + 0.1))
            | (cmd.use_acc[:, 2] & ~cmd.use_vel[:, 2] & ~cmd.use_pos[:, 2]
               & (cmd.acc_enu_m_s2[:, 2] > 0.05))
        )
        if self.px4:
            self._px4_takeoff_ramp(t, cmd, climb)
        # on the ground and not asked to climb: stay put (motors at idle)
        lifting = climb & self.armed & (self.px4 | to)
        if self.px4:
            lifting &= t >= self.ramp_t0
        idle = self.ground & ~lifting
        if np.any(idle):
            cmd.use_pos[idle] = True
            cmd.use_vel[idle] = False
            cmd.use_acc[idle] = False
            cmd.pos_enu_m[idle] = pos[idle]
            cmd.pos_enu_m[idle, 2] = 0.0
        return cmd

    def _px4_takeoff_ramp(self, t: float, cmd: Command, climb: np.ndarray) -> None:
        """PX4 TakeoffHandling: after MPC_SPOOLUP_TIME since arming, the first climb of a landed
        vehicle ramps its upward speed from 0 over MPC_TKO_RAMP_T (any mode, offboard too)."""
        p = self.params[0]
        spool, ramp_t = p["MPC_SPOOLUP_TIME"], max(p["MPC_TKO_RAMP_T"], 1e-3)
        start = (self.armed & self.ground & climb & ~np.isfinite(self.ramp_t0)
                 & (t >= self.armed_t + spool))
        self.ramp_t0[start] = t
        ramping = self.armed & np.isfinite(self.ramp_t0) & (t - self.ramp_t0 < ramp_t)
        if not np.any(ramping):
            return
        frac = np.clip((t - self.ramp_t0[ramping]) / ramp_t, 0.0, 1.0)
        up = np.where(cmd.use_vel[ramping, 2], np.maximum(cmd.vel_enu_m_s[ramping, 2], 0.0),
                      p["MPC_TKO_SPEED"])
        pz = cmd.use_pos[ramping, 2]
        vz = np.where(
            pz, self.vp.kp_pos * (cmd.pos_enu_m[ramping, 2] - self.state.pos_enu_m[ramping, 2]),
            cmd.vel_enu_m_s[ramping, 2],
        )
        idx = np.nonzero(ramping)[0]
        cmd.use_pos[idx, 2] = False
        cmd.use_vel[idx, 2] = True
        cmd.vel_enu_m_s[idx, 2] = np.minimum(vz, up * frac)

    def _takeoff_speed(self) -> tuple[float, float]:
        p = self.params[0]
        if self.px4:
            return p["MPC_TKO_SPEED"], p["MPC_TKO_RAMP_T"]
        return 1.0, 1.0  # ArduCopter GUIDED takeoff climbs at about 1 m/s (measured)

    def _land_speed(self, z: np.ndarray) -> np.ndarray:
        p = self.params[0]
        if self.px4:
            slow, fast, alt1 = p["MPC_LAND_SPEED"], p["MPC_Z_VEL_MAX_DN"], p["MPC_LAND_ALT1"]
        else:
            slow = p["LAND_SPEED"] / 100.0
            fast = (p["LAND_SPEED_HIGH"] or p["WPNAV_SPEED_DN"]) / 100.0
            alt1 = p["LAND_ALT_LOW"] / 100.0
        return np.where(z > alt1, fast, slow)

    def _after_step(self, t: float, dt: float) -> None:
        """Mode logic after the physics: ground contact, takeoff done, failsafes, auto-disarm."""
        self._dt = dt
        pos, vel = self.state.pos_enu_m, self.state.vel_enu_m_s
        g = on_ground(self.state)
        self.ground = g
        armed = self.armed
        self.has_flown |= armed & (pos[:, 2] > 0.3)
        self.ground_t = np.where(armed & g, self.ground_t + dt, 0.0)
        beh = self.flavor.behaviour_of[self.mode]
        # braking finished -> hold where it stopped
        done_brake = self.braking & (np.linalg.norm(vel, axis=1) < 0.05)
        if np.any(done_brake):
            self.hold_pos[done_brake] = pos[done_brake]
            self.braking[done_brake] = False
        # takeoff complete
        to_done = self.takeoff_active & armed & (pos[:, 2] >= self.takeoff_alt - 0.1)
        for i in np.nonzero(to_done)[0]:
            self.takeoff_active[i] = False
            self.hold_pos[i] = [pos[i, 0], pos[i, 1], self.takeoff_alt[i]]
            if self.flavor.post_takeoff_mode is not None:
                self._set_mode(int(i), self.flavor.mode_index(self.flavor.post_takeoff_mode), t,
                               keep_hold=True)
        # RTL phases
        rtl = beh == Behaviour.RTL
        if np.any(rtl):
            up = rtl & (self.rtl_phase == 0) & (pos[:, 2] >= self.rtl_alt - 0.2)
            self.rtl_phase[up] = 1
            d = np.hypot(*(pos[:, 0:2] - self.home_enu_m[:, 0:2]).T)
            home = rtl & (self.rtl_phase == 1) & (d < 1.0)
            self.hold_pos[home, 0:2] = self.home_enu_m[home, 0:2]
            self.rtl_phase[home] = 2
        # flavour failsafes on setpoint loss
        since = t - self.last_sp_t
        if self.px4:
            off = armed & (self.mode == self.flavor.mode_index("OFFBOARD"))
            lost = off & (since > self._p("COM_OF_LOSS_T") + 0.2)
            for i in np.nonzero(lost)[0]:
                self._px4_offboard_failsafe(int(i), t)
        else:
            guided = self.mode == self.flavor.mode_index("GUIDED")
            tout = guided & self.sp_timed & self.sp_valid & (since > self._p("GUID_TIMEOUT"))
            if np.any(tout):
                self.sp_valid[tout] = False
                self.braking[tout] = True
        # battery drain (flying costs more than idling armed)
        drain = np.where(armed, np.where(g, 0.2, 1.0), 0.0) * dt / self.cfg.battery_endurance_s
        self.battery = np.clip(self.battery - drain, 0.0, 1.0)
        # landed state and auto-disarm
        self._landing_logic(t, g, beh)

    def _landing_logic(self, t: float, g: np.ndarray, beh: np.ndarray) -> None:
        armed = self.armed
        landing_beh = (beh == Behaviour.LAND) | ((beh == Behaviour.RTL) & (self.rtl_phase == 2))
        if self.px4:
            # land detector: on the ground ~3.5 s in an auto/offboard mode (not without sticks)
            looks_landed = g & armed & (beh != Behaviour.SINK)
            self.land_detect_t = np.where(looks_landed, self.land_detect_t + self._dt, 0.0)
            detect = looks_landed & (self.land_detect_t >= 3.5)
            never = armed & ~self.has_flown
            landed = ~armed & g | detect | (never & g)
            disarm_prflt = never & ~np.isfinite(self.ramp_t0) & (
                t - self.armed_t > self._p("COM_DISARM_PRFLT"))
            disarm_land = self.has_flown & detect & (
                self.land_detect_t >= 3.5 + self._p("COM_DISARM_LAND"))
            self.ramp_t0[(detect & self.has_flown) | ~armed] = np.inf
            disarm = armed & (disarm_prflt | disarm_land) & ~self.takeoff_active
        else:
            landed = g & (~armed | ~self.has_flown | (self.ground_t >= 1.0))
            disarm_land = armed & landing_beh & g & (self.ground_t >= 2.0)
            disarm_idle = (armed & g & ~self.takeoff_active
                           & (self.ground_t >= self._p("DISARM_DELAY")))
            disarm = disarm_land | disarm_idle
        in_air = ~landed
        ls = np.where(landed, mavc.MAV_LANDED_STATE_ON_GROUND, mavc.MAV_LANDED_STATE_IN_AIR)
        ls = np.where(in_air & self.takeoff_active, mavc.MAV_LANDED_STATE_TAKEOFF, ls)
        ls = np.where(in_air & landing_beh & armed, mavc.MAV_LANDED_STATE_LANDING, ls)
        self.landed_state = ls.astype(np.int64)
        if not self.px4:
            touchdown = landing_beh & g & armed & (self.ground_t > 0) & (self.ground_t <= 0.0101)
            for i in np.nonzero(touchdown)[0]:
                self._text(int(i), mavc.MAV_SEVERITY_INFO,
                           f"SIM Hit ground at {abs(self._touchdown_v(int(i))):.6f} m/s")
        for i in np.nonzero(disarm)[0]:
            self._disarm(int(i), t)

    def _touchdown_v(self, i: int) -> float:
        return float(self._land_speed(np.array([0.0]))[0])

    # ------------------------------------------------------------------ mode helpers
    def _set_mode(self, i: int, idx: int, t: float, keep_hold: bool = False) -> None:
        old = int(self.mode[i])
        self.mode[i] = idx
        beh = self.flavor.behaviour_of[idx]
        pos = self.state.pos_enu_m[i]
        if not keep_hold:
            self.hold_pos[i] = pos
            if self.ground[i]:
                self.hold_pos[i, 2] = 0.0
        self.braking[i] = False
        if beh == Behaviour.TAKEOFF:
            self._start_takeoff(i, t, None)
        elif self.px4 or beh != Behaviour.SETPOINT:
            self.takeoff_active[i] = False
        if beh == Behaviour.RTL:
            self.rtl_phase[i] = 0
            self.rtl_alt[i] = max(pos[2], self._rtl_alt())
        if beh == Behaviour.SETPOINT and not self.px4:
            self.sp_valid[i] = False  # GUIDED starts by holding
        if old != idx and self.flavor.heartbeat_on_mode_change:
            self._send(i, self._msg_heartbeat(i))

    def _land_mode(self) -> int:
        return self.flavor.mode_index("AUTO.LAND" if self.px4 else "LAND")

    def _unknown_result(self) -> int:
        """Result for an unknown mode / message: PX4 UNSUPPORTED, ArduPilot FAILED."""
        return int(mavc.MAV_RESULT_UNSUPPORTED if self.px4 else mavc.MAV_RESULT_FAILED)

    def _rtl_alt(self) -> float:
        p = self.params[0]
        return p["RTL_RETURN_ALT"] if self.px4 else p["RTL_ALT"] / 100.0

    def _start_takeoff(self, i: int, t: float, alt_rel_m: float | None) -> None:
        if alt_rel_m is None:
            alt_rel_m = self.params[i]["MIS_TAKEOFF_ALT"] if self.px4 else 1.0
        self.takeoff_active[i] = True
        self.takeoff_alt[i] = self.home_enu_m[i, 2] + alt_rel_m
        self.takeoff_t0[i] = t
        self.hold_pos[i] = self.state.pos_enu_m[i]

    def _px4_offboard_failsafe(self, i: int, t: float) -> None:
        act = int(self.params[i]["COM_OBL_RC_ACT"])
        target = {0: "POSCTL", 1: "ALTCTL", 2: "MANUAL", 3: "AUTO.RTL", 4: "AUTO.LAND",
                  5: "AUTO.LOITER"}.get(act, "AUTO.LAND")
        self._set_mode(i, self.flavor.mode_index(target), t)
        self.failsafe[i] = True

    def _arm(self, i: int, t: float) -> None:
        self.armed[i] = True
        self.armed_t[i] = t
        self.has_flown[i] = False
        self.ground_t[i] = 0.0
        self.ramp_t0[i] = np.inf
        self.land_detect_t[i] = 0.0
        self.home_enu_m[i] = self.state.pos_enu_m[i]
        self.hold_pos[i] = self.state.pos_enu_m[i]
        if self.flavor.behaviour_of[self.mode[i]] == Behaviour.TAKEOFF:
            self.takeoff_t0[i] = t

    def _disarm(self, i: int, t: float) -> None:
        if not self.armed[i]:
            return
        self.armed[i] = False
        self.takeoff_active[i] = False
        self.sp_valid[i] = self.sp_valid[i] and self.px4
        if self.px4:
            if self.failsafe[i] or self.flavor.behaviour_of[self.mode[i]] == Behaviour.LAND:
                um = int(self.user_mode[i])
                if self.flavor.behaviour_of[um] == Behaviour.TAKEOFF:
                    um = self.flavor.mode_index("AUTO.LOITER")
                self.mode[i] = um
            self.failsafe[i] = False
        else:
            self.failsafe[i] = False
            self.prearm_next_t[i] = t + 30.0
            self._text(i, mavc.MAV_SEVERITY_INFO, "Disarming motors")

    # ------------------------------------------------------------------ readiness
    def _offboard_stream_ok(self, i: int) -> bool:
        t = self.t
        return bool(t - self.last_sp_t[i] < 0.5 and t - self.stream_start_t[i] > 1.0)

    def _px4_ready(self, i: int, mode_idx: int | None = None) -> bool:
        m = int(self.mode[i] if mode_idx is None else mode_idx)
        if not (self.gps_ok[i] and self.ekf_ok[i] and self.flavor.can_arm_of[m]):
            return False
        if self.flavor.mode_names[m] == "OFFBOARD" and not self._offboard_stream_ok(i):
            return False
        return bool(self.battery[i] > 0.1)

    def _ap_arm_reasons(self, i: int) -> list[str]:
        reasons = []
        spec = self.flavor.modes[int(self.mode[i])]
        needs_pos = spec.behaviour not in (Behaviour.SINK,)
        if not self.gps_ok[i]:
            reasons.append("AHRS: waiting for home")
        elif needs_pos and not self.ekf_ok[i]:
            reasons.append("Need Position Estimate")
        if not spec.can_arm:
            reasons.append("Mode not armable")
        if self.battery[i] <= 0.1:
            reasons.append("Battery 1 below minimum arming capacity")
        return reasons

    def _ready_array(self) -> np.ndarray:
        if self.px4:
            return np.array([self._px4_ready(i) for i in range(self.n)])
        return self.ekf_ok.copy()

    # ------------------------------------------------------------------ geodetic
    def _geodetic(self) -> np.ndarray:
        """``(N, 3)`` lat deg, lon deg, alt m AMSL of the true positions (cached per tick)."""
        if self._geo_cache_t != self.t:
            p = self.state.pos_enu_m
            lat0, lon0, h0 = self.home_geo
            lat, lon, alt = pymap3d.enu2geodetic(p[:, 0], p[:, 1], p[:, 2], lat0, lon0, h0)
            self._geo = np.stack([lat, lon, alt], axis=1)
            self._geo_cache_t = self.t
        return self._geo

    def _voltage(self) -> np.ndarray:
        cells = self.flavor.battery_cells
        return cells * (3.5 + 0.7 * self.battery)

    # ------------------------------------------------------------------ streams
    def _streams(self) -> None:
        t = self.t
        due = self.next_due <= t
        if not due.any():
            return
        silent = self.faults.silent_at_s <= t
        cols = np.nonzero(due.any(axis=0))[0]
        for k in cols:
            name = self.stream_names[k]
            idx = np.nonzero(due[:, k])[0]
            iv = self.interval[idx, k]
            # keep the schedule (a late tick is made up at the next one) unless far behind
            nd = self.next_due[idx, k] + iv
            nd = np.where(nd <= t - 0.25, t + iv, nd)
            self.next_due[idx, k] = nd
            build = _BUILDERS[name]
            for i in idx:
                if silent[i]:
                    continue
                msg = build(self, int(i))
                if msg is not None:
                    self._send(int(i), msg)
                    self.msgs_out_by_type[name] = self.msgs_out_by_type.get(name, 0) + 1

    def set_interval(self, i: int, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 disables, 0 restores the default, > 0 sets (us).

        Returns False when the message id is not one the dialect knows.
        """
        if msg_id not in self.dialect.mavlink_map:
            return False
        k = self._stream_of_id.get(int(msg_id))
        if k is None:
            return True  # known message this emulator does not produce: accepted, nothing sent
        if interval_us < 0:
            iv = np.inf
        elif interval_us == 0:
            iv = self.stream_default[k]
        else:
            iv = interval_us * 1e-6
        self.interval[i, k] = iv
        self.next_due[i, k] = self.t if np.isfinite(iv) else np.inf
        return True

    # ------------------------------------------------------------------ message builders
    def _local_ned(self, i: int) -> tuple[list[float], list[float]]:
        """Reported local NED position (m, about the boot point) and velocity (m/s) of ``i``.

        Computed for all vehicles at once per tick (vectorised) and cached as Python lists.
        """
        if self._ned_cache_t != self.t:
            d = self.state.pos_enu_m - self.start_enu_m
            v = self.state.vel_enu_m_s
            pos = np.stack([d[:, 1], d[:, 0], -d[:, 2]], axis=1)
            if self.cfg.faults.pos_noise_m > 0:
                pos = pos + self.faults.noise(pos.shape)
            self._ned_pos = pos.tolist()
            self._ned_vel = np.stack([v[:, 1], v[:, 0], -v[:, 2]], axis=1).tolist()
            self._ned_cache_t = self.t
        return self._ned_pos[i], self._ned_vel[i]

    def _boot_ms(self) -> int:
        return int(self.t * 1000) & 0xFFFFFFFF

    def _msg_heartbeat(self, i: int) -> Any:
        m = int(self.mode[i])
        base = mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | int(self.flavor.flags_of[m])
        if self.armed[i]:
            base |= mavc.MAV_MODE_FLAG_SAFETY_ARMED
        ready = self._px4_ready(i) if self.px4 else bool(self.ekf_ok[i])
        st = self.flavor.system_status_one(
            bool(self.armed[i]), ready, bool(self.failsafe[i]), not bool(self.ground[i])
        )
        return _m(mavc.MAVLink_heartbeat_message,
            mavc.MAV_TYPE_QUADROTOR, self.flavor.autopilot, base, int(self.flavor.custom_of[m]),
            int(st), 3,
        )

    def _sensor_bits(self, i: int) -> tuple[int, int, int]:
        s = mavc
        present = (
            s.MAV_SYS_STATUS_SENSOR_3D_GYRO | s.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | s.MAV_SYS_STATUS_SENSOR_3D_MAG | s.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | s.MAV_SYS_STATUS_SENSOR_GPS | s.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | s.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | s.MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | s.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
            | s.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
            | s.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | s.MAV_SYS_STATUS_AHRS
            | s.MAV_SYS_STATUS_SENSOR_BATTERY | s.MAV_SYS_STATUS_PREARM_CHECK
        )
        health = present
        if not self.gps_ok[i]:
            health &= ~s.MAV_SYS_STATUS_SENSOR_GPS
        if not self.ekf_ok[i]:
            health &= ~s.MAV_SYS_STATUS_AHRS
        if not (self._px4_ready(i) if self.px4 else self.ekf_ok[i]):
            health &= ~s.MAV_SYS_STATUS_PREARM_CHECK
        if self.battery[i] <= 0.1:
            health &= ~s.MAV_SYS_STATUS_SENSOR_BATTERY
        return present, present, health

    def _msg_sys_status(self, i: int) -> Any:
        present, enabled, health = self._sensor_bits(i)
        v_mv = int(self._voltage()[i] * 1000)
        cur = int(1500 if self.armed[i] and not self.ground[i] else 50)
        return _m(mavc.MAVLink_sys_status_message,
            present, enabled, health, 150, v_mv, cur, int(round(self.battery[i] * 100)),
            0, 0, 0, 0, 0, 0,
        )

    def _msg_ext_sys_state(self, i: int) -> Any:
        vtol = mavc.MAV_VTOL_STATE_UNDEFINED if self.px4 else mavc.MAV_VTOL_STATE_MC
        return _m(mavc.MAVLink_extended_sys_state_message, vtol, int(self.landed_state[i]))

    def _msg_battery(self, i: int) -> Any:
        volts = [int(self._voltage()[i] * 1000)] + [65535] * 9
        rem = int(round(self.battery[i] * 100))
        return _m(mavc.MAVLink_battery_status_message,
            0, mavc.MAV_BATTERY_FUNCTION_ALL, mavc.MAV_BATTERY_TYPE_LIPO, 32767, volts,
            1500 if self.armed[i] else 50, int((1 - self.battery[i]) * 3300), -1, rem, 0,
            (mavc.MAV_BATTERY_CHARGE_STATE_OK if rem > 15
             else mavc.MAV_BATTERY_CHARGE_STATE_CRITICAL),
        )

    def _msg_gps_raw(self, i: int) -> Any:
        t_us = int(self.t * 1e6)
        if not self.gps_ok[i]:
            return _m(mavc.MAVLink_gps_raw_int_message,
                t_us if self.px4 else 0, mavc.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 65535, 65535, 0, 0, 0
            )
        lat, lon, alt = self._geodetic()[i]
        v = self.state.vel_enu_m_s[i]
        gs = math.hypot(v[0], v[1])
        cog = int((math.degrees(math.atan2(v[0], v[1])) % 360) * 100) if gs > 0.1 else 0
        return _m(mavc.MAVLink_gps_raw_int_message,
            t_us, self.flavor.fix_type_ok, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
            70, 110, int(gs * 100), cog, 10, int(alt * 1000), 900, 1780, 400, 0,
        )

    def _msg_global_pos(self, i: int) -> Any:
        if not self.gps_ok[i]:
            if self.px4:
                return None  # PX4 publishes no global position before its estimate has one
            # ArduCopter sends it when asked, all zeros until the GPS has a fix (as traced)
            return _m(mavc.MAVLink_global_position_int_message, self._boot_ms(), 0, 0, 0, 0, 0, 0,
                                                            0, 0)
        lat, lon, alt = self._geodetic()[i]
        p = self.state.pos_enu_m[i]
        v = self.state.vel_enu_m_s[i]
        rel = p[2] - self.home_enu_m[i, 2]
        if self.cfg.faults.pos_noise_m > 0:
            nz = self.faults.noise((3,))
            lat += nz[1] / 111_320.0
            lon += nz[0] / (111_320.0 * math.cos(math.radians(lat)))
            alt += nz[2]
            rel += nz[2]
        hdg = int((math.degrees(self.yaw_rad[i]) % 360) * 100)
        return _m(mavc.MAVLink_global_position_int_message,
            self._boot_ms(), int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int(rel * 1000),
            int(v[1] * 100), int(v[0] * 100), int(-v[2] * 100), hdg,
        )

    def _msg_local_pos(self, i: int) -> Any:
        if not self.ekf_ok[i] and not self.px4:
            return None  # ArduPilot: no local position before the EKF has an origin and GPS
        pos, vel = self._local_ned(i)
        return _m(mavc.MAVLink_local_position_ned_message, self._boot_ms(), *pos, *vel)

    def _attitude(self, i: int) -> tuple[float, float, float]:
        a = self.acc_enu[i]
        yaw = float(self.yaw_rad[i])
        a_n, a_e = a[1], a[0]
        fwd = a_n * math.cos(yaw) + a_e * math.sin(yaw)
        right = -a_n * math.sin(yaw) + a_e * math.cos(yaw)
        g = 9.80665 + a[2]
        return math.atan2(right, g), -math.atan2(fwd, g), yaw

    def _msg_attitude(self, i: int) -> Any:
        roll, pitch, yaw = self._attitude(i)
        yaw_w = yaw if yaw <= math.pi else yaw - 2 * math.pi
        return _m(mavc.MAVLink_attitude_message, self._boot_ms(), roll, pitch, yaw_w, 0.0, 0.0, 0.0)

    def _msg_attitude_q(self, i: int) -> Any:
        roll, pitch, yaw = self._attitude(i)
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
        cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
        q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
             cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
        return _m(mavc.MAVLink_attitude_quaternion_message, self._boot_ms(), *q, 0.0, 0.0, 0.0)

    def _home_geo(self, i: int) -> tuple[float, float, float]:
        h = self.home_enu_m[i]
        lat0, lon0, h0 = self.home_geo
        lat, lon, alt = pymap3d.enu2geodetic(h[0], h[1], h[2], lat0, lon0, h0)
        return float(lat), float(lon), float(alt)

    def _msg_home(self, i: int) -> Any:
        if not self.gps_ok[i] and not (self.px4 and self.t > 0.5):
            return None
        lat, lon, alt = self._home_geo(i)
        d = self.home_enu_m[i] - self.start_enu_m[i]
        return _m(mavc.MAVLink_home_position_message,
            int(lat * 1e7), int(lon * 1e7), int(alt * 1000), float(d[1]), float(d[0]), float(-d[2]),
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int(self.t * 1e6),
        )

    def _msg_origin(self, i: int) -> Any:
        if not self.gps_ok[i] and not self.px4:
            return None
        lat, lon, alt = self.origin_geo[i]
        return _m(mavc.MAVLink_gps_global_origin_message,
            int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int(self.t * 1e6)
        )

    def _send_home(self, i: int) -> None:
        for build in (self._msg_origin, self._msg_home):
            msg = build(i)
            if msg is not None:
                self._send(i, msg)

    def _msg_altitude(self, i: int) -> Any:
        _, _, alt = self._geodetic()[i]
        p = self.state.pos_enu_m[i]
        rel = float(p[2] - self.home_enu_m[i, 2])
        local = float(p[2] - self.start_enu_m[i, 2])
        return _m(mavc.MAVLink_altitude_message,
            int(self.t * 1e6), float(alt), float(alt), local, rel, float("nan"), float(p[2])
        )

    def _msg_vfr_hud(self, i: int) -> Any:
        v = self.state.vel_enu_m_s[i]
        _, _, alt = self._geodetic()[i]
        gs = math.hypot(v[0], v[1])
        hdg = int(math.degrees(self.yaw_rad[i]) % 360)
        thr = 50 if self.armed[i] and not self.ground[i] else 0
        return _m(mavc.MAVLink_vfr_hud_message, gs, gs, hdg, thr, float(alt), float(v[2]))

    def _msg_timesync(self, i: int) -> Any:
        return _m(mavc.MAVLink_timesync_message, 0, int(self.t * 1e9))

    def _msg_system_time(self, i: int) -> Any:
        return _m(mavc.MAVLink_system_time_message, int(time.time() * 1e6), self._boot_ms())

    def _msg_autopilot_version(self, i: int) -> Any:
        uid = int(self.sysid[i]) + (int(self.network[i]) << 16) + 0x5A17_0000_0000
        return _m(mavc.MAVLink_autopilot_version_message,
            self.flavor.capabilities, self.flavor.flight_sw_version, 0, 0, 0,
            [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x0011, uid, [0] * 18,
        )

    # ------------------------------------------------------------------ handlers
    def _h_command(self, i: int, m: Any) -> None:
        is_int = m.get_type() == "COMMAND_INT"
        cmd = int(m.command)
        if is_int:
            params = [m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z]
        else:
            params = [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7]
        handler = _COMMANDS.get(cmd)
        if handler is None:
            self._ack(i, cmd, mavc.MAV_RESULT_UNSUPPORTED, m)
            return
        handler(self, i, cmd, params, m)

    def _c_arm(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        t = self.t
        force = abs(p[1] - 21196.0) < 0.5
        if p[0] >= 0.5:
            if self.armed[i]:
                self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
                return
            if self.px4:
                if not force and not self._px4_ready(i):
                    self._ack(i, cmd, mavc.MAV_RESULT_TEMPORARILY_REJECTED, m)
                    self._text(i, mavc.MAV_SEVERITY_CRITICAL, PX4Flavor.ARM_DENIED_TEXT)
                    return
                self._arm(i, t)
                self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
            else:
                reasons = [] if force else self._ap_arm_reasons(i)
                if reasons:
                    self._ack(i, cmd, mavc.MAV_RESULT_FAILED, m)
                    for r in reasons:
                        self._text(i, mavc.MAV_SEVERITY_CRITICAL, "Arm: " + r)
                    return
                self._arm(i, t)
                self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
                self._text(i, mavc.MAV_SEVERITY_INFO, "Arming motors")
                self._send_home(i)
        else:
            if not self.armed[i]:
                self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
                return
            if not self.ground[i] and not force:
                if self.px4:
                    self._ack(i, cmd, mavc.MAV_RESULT_TEMPORARILY_REJECTED, m)
                    self._text(i, mavc.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
                else:
                    self._ack(i, cmd, mavc.MAV_RESULT_FAILED, m)
                    self._text(i, mavc.MAV_SEVERITY_CRITICAL, "Disarm: not landed")
                return
            self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
            self._disarm(i, t)

    def _c_set_mode(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        idx = self.flavor.mode_from_command(p[0], p[1], p[2])
        self._request_mode(i, cmd, idx, m)

    def _request_mode(self, i: int, cmd: int, idx: int | None, m: Any) -> None:
        t = self.t
        if idx is None:
            self._ack(i, cmd, self._unknown_result(), m)
            return
        name = self.flavor.mode_names[idx]
        if self.px4:
            if name == "OFFBOARD" and not self._offboard_stream_ok(i):
                # PX4 v1.16 answers twice: ACCEPTED, then the commander's TEMPORARILY_REJECTED
                self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
                self._ack(i, cmd, mavc.MAV_RESULT_TEMPORARILY_REJECTED, m)
                return
            if self.flavor.behaviour_of[idx] == Behaviour.TAKEOFF and not self.armed[i]:
                pass  # accepted: takes off once armed
            self._set_mode(i, idx, t)
            self.user_mode[i] = idx
            self.failsafe[i] = False
            for _ in range(self.flavor.set_mode_acks):
                self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
            return
        spec = self.flavor.modes[idx]
        needs_pos = spec.behaviour not in (Behaviour.SINK,)
        if self.armed[i] and needs_pos and not self.ekf_ok[i]:
            self._ack(i, cmd, mavc.MAV_RESULT_FAILED, m)
            self._text(i, mavc.MAV_SEVERITY_WARNING,
                       f"Mode change to {name} failed: requires position")
            return
        self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
        if int(self.mode[i]) != idx:
            self._set_mode(i, idx, t)
            self.user_mode[i] = idx

    def _c_takeoff(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        t = self.t
        if self.px4:
            home_alt = self._home_geo(i)[2]
            min_alt = self.params[i]["MIS_TAKEOFF_ALT"]
            rel = min_alt
            if math.isfinite(p[6]):
                rel = p[6] - home_alt
                if rel < min_alt:
                    if rel < min_alt - 0.1:
                        self._text(i, mavc.MAV_SEVERITY_CRITICAL,
                                   f"Using minimum takeoff altitude: {min_alt:.2f} m")
                    rel = min_alt
            idx = self.flavor.mode_index("AUTO.TAKEOFF")
            self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
            self._set_mode(i, idx, t)
            self.user_mode[i] = idx
            self.failsafe[i] = False
            self._start_takeoff(i, t, rel)
            return
        guided = self.flavor.mode_names[int(self.mode[i])] == "GUIDED"
        if not (guided and self.armed[i] and self.ground[i]):
            self._ack(i, cmd, mavc.MAV_RESULT_FAILED, m)
            return
        alt = p[6] if math.isfinite(p[6]) else 0.0
        alt = max(alt, self.params[i]["PILOT_TKOFF_ALT"] / 100.0, 1.0)
        self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
        self.sp_valid[i] = False
        self._start_takeoff(i, t, alt)

    def _c_land(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        self._mode_by_command(i, cmd, "AUTO.LAND" if self.px4 else "LAND", m)

    def _c_rtl(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        self._mode_by_command(i, cmd, "AUTO.RTL" if self.px4 else "RTL", m)

    def _mode_by_command(self, i: int, cmd: int, name: str, m: Any) -> None:
        idx = self.flavor.mode_index(name)
        self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
        self._set_mode(i, idx, self.t)
        if self.px4:
            if not self.failsafe[i]:
                self.user_mode[i] = idx
            self.failsafe[i] = False
        else:
            self.user_mode[i] = idx

    def _c_message_interval(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        ok = self.set_interval(i, int(p[0]), float(p[1]))
        self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED if ok else mavc.MAV_RESULT_FAILED, m)

    def _c_request_message(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        msg_id = int(p[0])
        build = _ON_REQUEST.get(msg_id)
        if build is None:
            self._ack(i, cmd, self._unknown_result(), m)
            return
        msg = build(self, i)
        if msg is None:
            self._ack(i, cmd, mavc.MAV_RESULT_FAILED, m)
            return
        self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
        self._send(i, msg)

    def _c_capabilities(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED, m)
        self._send(i, self._msg_autopilot_version(i))

    def _c_get_home(self, i: int, cmd: int, p: list[float], m: Any) -> None:
        msg = self._msg_home(i)
        ok = msg is not None
        self._ack(i, cmd, mavc.MAV_RESULT_ACCEPTED if ok else mavc.MAV_RESULT_FAILED, m)
        if msg is not None:
            self._send(i, msg)

    def _h_set_mode(self, i: int, m: Any) -> None:
        idx = self.flavor.mode_from_custom(int(m.custom_mode))
        if idx is None and self.px4:
            main, sub = (int(m.custom_mode) >> 16) & 0xFF, (int(m.custom_mode) >> 24) & 0xFF
            idx = self.flavor.mode_from_command(m.base_mode, main, sub)
        if not int(m.base_mode) & mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            idx = None
        ack_cmd = mavc.MAV_CMD_DO_SET_MODE if self.px4 else mavc.MAVLINK_MSG_ID_SET_MODE
        self._request_mode(i, ack_cmd, idx, m)

    def _h_heartbeat(self, i: int, m: Any) -> None:
        pass  # a GCS heartbeat: only noted as traffic (last_gcs_t)

    def _h_timesync(self, i: int, m: Any) -> None:
        if m.tc1 == 0:
            self._send(i, _m(mavc.MAVLink_timesync_message, int(self.t * 1e9), m.ts1))

    def _h_setpoint_local(self, i: int, m: Any) -> None:
        frame = int(m.coordinate_frame)
        if frame not in self.flavor.frames:
            return
        pos_ned = np.array([m.x, m.y, m.z], dtype=float)
        vel_ned = np.array([m.vx, m.vy, m.vz], dtype=float)
        acc_ned = np.array([m.afx, m.afy, m.afz], dtype=float)
        cur_ned = self._true_local_ned(i)
        body = frame in (mavc.MAV_FRAME_BODY_NED, mavc.MAV_FRAME_BODY_OFFSET_NED)
        if body:
            c, s = math.cos(self.yaw_rad[i]), math.sin(self.yaw_rad[i])
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            vel_ned, acc_ned = rot @ vel_ned, rot @ acc_ned
            pos_ned = cur_ned + rot @ pos_ned
        elif frame == mavc.MAV_FRAME_LOCAL_OFFSET_NED:
            pos_ned = cur_ned + pos_ned
        self._apply_setpoint(i, int(m.type_mask), pos_ned, vel_ned, acc_ned, m.yaw, m.yaw_rate)

    def _h_setpoint_global(self, i: int, m: Any) -> None:
        frame = int(m.coordinate_frame)
        if frame not in (mavc.MAV_FRAME_GLOBAL_INT, mavc.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                         mavc.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, mavc.MAV_FRAME_GLOBAL,
                         mavc.MAV_FRAME_GLOBAL_RELATIVE_ALT):
            return
        lat0, lon0, h0 = self.home_geo
        alt = float(m.alt)
        if frame != mavc.MAV_FRAME_GLOBAL_INT and frame != mavc.MAV_FRAME_GLOBAL:
            alt += self._home_geo(i)[2]
        e, n_, u = pymap3d.geodetic2enu(m.lat_int * 1e-7, m.lon_int * 1e-7, alt, lat0, lon0, h0)
        d = np.array([e, n_, u]) - self.start_enu_m[i]
        pos_ned = np.array([d[1], d[0], -d[2]])
        vel_ned = np.array([m.vx, m.vy, m.vz], dtype=float)
        acc_ned = np.array([m.afx, m.afy, m.afz], dtype=float)
        self._apply_setpoint(i, int(m.type_mask), pos_ned, vel_ned, acc_ned, m.yaw, m.yaw_rate)

    def _true_local_ned(self, i: int) -> np.ndarray:
        d = self.state.pos_enu_m[i] - self.start_enu_m[i]
        return np.array([d[1], d[0], -d[2]])

    def _apply_setpoint(
        self, i: int, type_mask: int, pos_ned: np.ndarray, vel_ned: np.ndarray,
        acc_ned: np.ndarray, yaw: float, yaw_rate: float,
    ) -> None:
        t = self.t
        mode_name = self.flavor.mode_names[int(self.mode[i])]
        if not self.px4 and mode_name != "GUIDED":
            return  # ArduCopter ignores SET_POSITION_TARGET_* outside GUIDED
        if t - self.last_sp_t[i] > 0.5:
            self.stream_start_t[i] = t
        self.last_sp_t[i] = t
        res = self.flavor.read_setpoint(
            type_mask, np.isfinite(pos_ned), np.isfinite(vel_ned), np.isfinite(acc_ned)
        )
        pos_ned, vel_ned, acc_ned = (np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)
                                     for x in (pos_ned, vel_ned, acc_ned))
        if not res.valid:
            # ArduPilot: mode_guided.init(true) stops; PX4: the position controller rejects the
            # setpoint and the vehicle stops where it is
            self.sp_valid[i] = False
            self.braking[i] = True
            self.takeoff_active[i] = self.takeoff_active[i] and self.px4
            return
        self.sp_pos[i] = self.start_enu_m[i] + np.array([pos_ned[1], pos_ned[0], -pos_ned[2]])
        self.sp_vel[i] = [vel_ned[1], vel_ned[0], -vel_ned[2]]
        self.sp_acc[i] = [acc_ned[1], acc_ned[0], -acc_ned[2]]
        # NED axis k -> ENU axis: n->y(1), e->x(0), d->z(2)
        perm = [1, 0, 2]
        self.sp_use_pos[i] = res.use_pos[perm]
        self.sp_use_vel[i] = res.use_vel[perm]
        self.sp_use_acc[i] = res.use_acc[perm]
        self.sp_valid[i] = True
        self.sp_timed[i] = not bool(res.use_pos.all())
        self.braking[i] = False
        if not type_mask & mavc.POSITION_TARGET_TYPEMASK_YAW_IGNORE and math.isfinite(yaw):
            self.yaw_sp[i] = yaw
        if not self.px4 and self.takeoff_active[i]:
            self.takeoff_active[i] = False  # a new guided target ends the takeoff

    def _h_param_request_list(self, i: int, m: Any) -> None:
        n = len(self.param_names)
        for k, name in enumerate(self.param_names):
            self._send(i, self._param_value(i, name, k, n))

    def _h_param_request_read(self, i: int, m: Any) -> None:
        names = self.param_names
        if m.param_index >= 0:
            if m.param_index >= len(names):
                return
            name = names[m.param_index]
        else:
            name = m.param_id.decode() if isinstance(m.param_id, bytes) else str(m.param_id)
            name = name.rstrip("\x00")
            if name not in self.params[i]:
                return  # unknown: no answer, as both autopilots
        self._send(i, self._param_value(i, name, names.index(name), len(names)))

    def _h_param_set(self, i: int, m: Any) -> None:
        name = m.param_id.decode() if isinstance(m.param_id, bytes) else str(m.param_id)
        name = name.rstrip("\x00")
        if name not in self.params[i]:
            return
        ptype = self.flavor.params[name][1]
        value = float(m.param_value)
        if ptype != mavc.MAV_PARAM_TYPE_REAL32 and self.flavor.param_bytewise:
            value = float(struct.unpack("<i", struct.pack("<f", m.param_value))[0])
        elif ptype != mavc.MAV_PARAM_TYPE_REAL32:
            value = float(round(value))
        self.set_param(i, name, value)  # (a new sysid would take effect after a reboot)
        names = self.param_names
        self._send(i, self._param_value(i, name, names.index(name), len(names)))

    def _param_value(self, i: int, name: str, index: int, count: int) -> Any:
        ptype = self.flavor.params[name][1]
        v = self.params[i][name]
        if ptype != mavc.MAV_PARAM_TYPE_REAL32 and self.flavor.param_bytewise:
            wire = struct.unpack("<f", struct.pack("<i", int(v)))[0]
        else:
            wire = float(v)
        return _m(mavc.MAVLink_param_value_message, name.encode(), wire, ptype, count, index)

    def _h_request_data_stream(self, i: int, m: Any) -> None:
        if self.px4:
            return  # PX4 ignores REQUEST_DATA_STREAM
        groups = getattr(self.flavor, "data_streams", {})
        ids = list(groups) if m.req_stream_id == mavc.MAV_DATA_STREAM_ALL else [m.req_stream_id]
        for g in ids:
            for name in groups.get(g, ()):
                k = self.stream_names.index(name)
                if m.start_stop == 0 or m.req_message_rate == 0:
                    self.interval[i, k] = np.inf
                    self.next_due[i, k] = np.inf
                else:
                    self.interval[i, k] = 1.0 / float(m.req_message_rate)
                    self.next_due[i, k] = self.t

    def _h_led_control(self, i: int, m: Any) -> None:
        if self.px4:
            return
        if int(self.params[i].get("NTF_LED_OVERRIDE", 0)) != 1:
            return
        if m.instance == 42 and m.pattern == 42 and m.custom_len >= 3:
            self.rgb[i] = [m.custom_bytes[0], m.custom_bytes[1], m.custom_bytes[2]]


_BUILDERS: dict[str, Callable[[Emulator, int], Any]] = {
    "HEARTBEAT": Emulator._msg_heartbeat,
    "SYS_STATUS": Emulator._msg_sys_status,
    "EXTENDED_SYS_STATE": Emulator._msg_ext_sys_state,
    "BATTERY_STATUS": Emulator._msg_battery,
    "GPS_RAW_INT": Emulator._msg_gps_raw,
    "GLOBAL_POSITION_INT": Emulator._msg_global_pos,
    "LOCAL_POSITION_NED": Emulator._msg_local_pos,
    "ATTITUDE": Emulator._msg_attitude,
    "ATTITUDE_QUATERNION": Emulator._msg_attitude_q,
    "HOME_POSITION": Emulator._msg_home,
    "GPS_GLOBAL_ORIGIN": Emulator._msg_origin,
    "ALTITUDE": Emulator._msg_altitude,
    "VFR_HUD": Emulator._msg_vfr_hud,
    "TIMESYNC": Emulator._msg_timesync,
    "SYSTEM_TIME": Emulator._msg_system_time,
}

_ON_REQUEST: dict[int, Callable[[Emulator, int], Any]] = {
    getattr(mavc, f"MAVLINK_MSG_ID_{name}"): fn for name, fn in _BUILDERS.items()
}
_ON_REQUEST[mavc.MAVLINK_MSG_ID_AUTOPILOT_VERSION] = Emulator._msg_autopilot_version

_COMMANDS: dict[int, Callable[[Emulator, int, int, list[float], Any], None]] = {
    mavc.MAV_CMD_COMPONENT_ARM_DISARM: Emulator._c_arm,
    mavc.MAV_CMD_DO_SET_MODE: Emulator._c_set_mode,
    mavc.MAV_CMD_NAV_TAKEOFF: Emulator._c_takeoff,
    mavc.MAV_CMD_NAV_LAND: Emulator._c_land,
    mavc.MAV_CMD_NAV_RETURN_TO_LAUNCH: Emulator._c_rtl,
    mavc.MAV_CMD_SET_MESSAGE_INTERVAL: Emulator._c_message_interval,
    mavc.MAV_CMD_REQUEST_MESSAGE: Emulator._c_request_message,
    mavc.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: Emulator._c_capabilities,
    mavc.MAV_CMD_GET_HOME_POSITION: Emulator._c_get_home,
}

_HANDLERS: dict[str, Callable[[Emulator, int, Any], None]] = {
    "COMMAND_LONG": Emulator._h_command,
    "COMMAND_INT": Emulator._h_command,
    "SET_MODE": Emulator._h_set_mode,
    "HEARTBEAT": Emulator._h_heartbeat,
    "TIMESYNC": Emulator._h_timesync,
    "SET_POSITION_TARGET_LOCAL_NED": Emulator._h_setpoint_local,
    "SET_POSITION_TARGET_GLOBAL_INT": Emulator._h_setpoint_global,
    "PARAM_REQUEST_LIST": Emulator._h_param_request_list,
    "PARAM_REQUEST_READ": Emulator._h_param_request_read,
    "PARAM_SET": Emulator._h_param_set,
    "REQUEST_DATA_STREAM": Emulator._h_request_data_stream,
    "LED_CONTROL": Emulator._h_led_control,
}
