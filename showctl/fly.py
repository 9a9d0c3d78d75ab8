"""Fly a show in closed loop over a MAVLink fleet: the sequence, the live loop, abort and logs.

Sequence (issue 5)
------------------
1. **Discover** the expected vehicles (HEARTBEAT); on timeout name the missing ones; signing
   problems (wrong key, unsigned vehicle, vehicle signing without our key) are named per sysid.
2. **Telemetry**: SET_MESSAGE_INTERVAL for what the loop uses (REQUEST_DATA_STREAM fallback when a
   vehicle refuses it), and switch off what PX4 streams unasked and the loop does not use.
3. **Frames**: each vehicle's local-NED offset into the show frame is measured from
   GLOBAL_POSITION_INT against the show origin (see :mod:`showctl.link.fleet`). A show without an
   origin gets one from the vehicles: the assignment is searched over rigid placements that put the
   lowest-sysid vehicle at each start slot, and the origin is that vehicle's position minus its
   slot (heading 0). Documented in ``docs/flying.md``.
4. **Assignment**: by sysid where the show gives one, else scipy's ``linear_sum_assignment`` on
   horizontal distances to the start slots; refused when a vehicle is farther than
   ``safety.slot_tolerance_m`` from its slot.
5. **Live checks** (``showctl.preflight.live_checks``) and static checks; any finding refuses.
6. **Arm and take off**, wave by wave (drones whose slots are horizontally within ``2 rho_min`` of
   each other climb in different waves, so no two climbing drones come within ``rho_min``), each
   vertically to ``altitude_m + h_z(0)`` over its start slot, no sideways correction below
   ``safety.min_nav_altitude_m``. ArduCopter: GUIDED, arm (retried every 3 s, its PreArm/Arm
   reasons shown), NAV_TAKEOFF. PX4: a setpoint stream, arm, OFFBOARD (judged by HEARTBEAT),
   velocity climb. Wait until all hold their start positions.
7. **Show clock** at ``rate_hz``: freshest states, :class:`showctl.control.FormationController`
   (the same code as ``simulate``), setpoints and LED colours. A vehicle whose position is older
   than 0.5 s is *stale*: its position is predicted forward for avoidance and it is dropped from
   consensus; older than 3 s it is *lost*: it is commanded to land (in case it hears) and stays an
   obstacle at its predicted position.
8. **Land** (or RTL per ``safety.landing``), wait for disarm, report, write logs.

Abort: the first Ctrl-C / SIGTERM makes every vehicle hold (zero-velocity setpoints, a fresh
stream) for ``hold_s`` and then land; a second lands immediately. Vehicles armed on the ground are
disarmed. No vehicle is left in OFFBOARD/GUIDED without a live setpoint stream: setpoints flow
until the HEARTBEAT shows the landing mode.
"""

from __future__ import annotations

import contextlib
import csv
import gc
import math
import signal
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from showctl.backend import Setpoints
from showctl.errors import AbortedError, LinkError, SafetyError, ShowctlError
from showctl.frames import GeoOrigin
from showctl.link import messages as msgs
from showctl.link.autopilot import ARDUPILOT_DATA_STREAMS
from showctl.link.connection import Network, parse_signing_key, parse_tcp_spec, parse_udp_spec
from showctl.link.fleet import Fleet, FleetBackend, Key, StatusText, Vehicle
from showctl.outputs import atomic_output, write_json
from showctl.vehicle_status import VehicleStatus

# Per-drone phases of the sequence.
PENDING, ARMING, TAKEOFF, CLIMB, READY, SHOW, LANDING, DOWN, LOST = range(9)
_PHASE_NAMES = ("pending", "arming", "takeoff", "climb", "ready", "show", "landing", "down", "lost")


@dataclass
class FlyConfig:
    """Options of one flight (the CLI's options, plus timeouts tests may shorten).

    Attributes
    ----------
    rate_hz
        Loop rate, Hz.
    setpoint
        ``velocity``, ``acceleration`` or ``velocity+accel`` (type_masks in DESIGN.md).
    yes
        Skip the confirmation prompt.
    log_dir, json_out
        Where to write logs (``.tlog`` are written by the networks) and the JSON report.
    discover_timeout_s, ready_timeout_s, start_timeout_s, land_timeout_s
        Seconds allowed for discovery, for becoming ready and armed, for reaching the start
        positions, and for landing and disarming.
    stale_s, lost_s
        Position age (s) beyond which a vehicle is stale / lost.
    hold_s
        How long all vehicles hold after the first Ctrl-C before landing, s.
    climb_speed_m_s
        Vertical speed of the takeoff climb (capped by the show's limits), m/s.
    """

    rate_hz: float = 20.0
    setpoint: str = "velocity+accel"
    yes: bool = False
    log_dir: Path | None = None
    json_out: Path | None = None
    discover_timeout_s: float = 20.0
    ready_timeout_s: float = 120.0
    position_timeout_s: float = 90.0
    start_timeout_s: float = 60.0
    land_timeout_s: float = 60.0
    stale_s: float = 0.5
    lost_s: float = 3.0
    hold_s: float = 1.0
    climb_speed_m_s: float = 1.5
    arm_retry_s: float = 3.0
    command_timeout_s: float = 1.0
    command_retries: int = 3
    start_tolerance_m: float = 0.6
    anchoring: bool | None = True
    """Anchor the formation to the show's absolute reference (DESIGN: default on for fly, so
    the formation stands where the audience is; None: as the show file says)."""
    confirm: Callable[[str], bool] | None = None
    echo: Callable[[str], None] = print


class AbortSignal:
    """Counts Ctrl-C / SIGTERM while installed (level 1: hold then land; 2: land now)."""

    def __init__(self) -> None:
        self.level = 0
        self._old: dict[int, Any] = {}

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.level += 1

    @contextlib.contextmanager
    def installed(self) -> Iterator[AbortSignal]:
        """Install the handlers for SIGINT and SIGTERM (main thread only; else no-op)."""
        try:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[int(sig)] = signal.signal(sig, self._handler)
        except ValueError:  # not the main thread: the caller aborts by setting ``level``
            pass
        try:
            yield self
        finally:
            for signum, h in self._old.items():
                signal.signal(signum, h)
            self._old.clear()


def open_fleet(
    *,
    udp: Sequence[str] = (),
    tcp: Sequence[str] = (),
    signing_key: str | None = None,
    log_dir: Path | None = None,
    flavor: str = "auto",
    clock: Callable[[], float] | None = None,
) -> Fleet:
    """Open the networks of ``--udp``/``--tcp`` specs as one :class:`Fleet`.

    Each ``--udp`` spec is one network; all ``--tcp`` endpoints together are one more. With
    ``log_dir`` each network writes ``network<i>.tlog`` there.
    """
    key = parse_signing_key(signing_key) if signing_key else None
    specs = [parse_udp_spec(s) for s in udp]
    tcp_eps = [e for s in tcp for e in parse_tcp_spec(s)]
    if tcp_eps:
        specs.append(tcp_eps)
    if not specs:
        from showctl.errors import UsageError

        raise UsageError("no vehicles to talk to: give --udp SPEC, --tcp HOST:PORT or --sitl")
    nets: list[Network] = []
    try:
        for i, eps in enumerate(specs):
            tlog = None if log_dir is None else Path(log_dir) / f"network{i}.tlog"
            nets.append(Network(i, eps, signing_key=key, tlog_path=tlog))
    except ShowctlError:
        for n in nets:
            n.close()
        raise
    if clock is None:
        return Fleet(nets, flavor=flavor)
    return Fleet(nets, flavor=flavor, clock=clock)


@dataclass
class FlyReport:
    """What happened; ``as_dict()`` is the ``--json`` output."""

    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return self.data


def _words(v: Vehicle) -> str:
    return v.name()


def assign_by_distance(
    vehicle_xy_m: np.ndarray, slot_xy_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal assignment of vehicles to slots (sum of horizontal distances).

    Parameters
    ----------
    vehicle_xy_m
        ``(M, 2)`` vehicle positions, show frame, m.
    slot_xy_m
        ``(N, 2)`` start slots, m; ``M >= N``.

    Returns
    -------
    vehicle_of_slot, distance_m
        ``(N,)`` index into the vehicles for each slot, and its distance to the slot.
    """
    cost = np.linalg.norm(vehicle_xy_m[:, None, :] - slot_xy_m[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(cost)
    out = np.empty(len(slot_xy_m), dtype=int)
    out[cols] = rows
    return out, cost[out, np.arange(len(slot_xy_m))]


def takeoff_waves(slot_xy_m: np.ndarray, radius_m: float) -> np.ndarray:
    """Greedy colouring: ``(N,)`` wave index so that slots closer than ``radius_m`` differ."""
    n = len(slot_xy_m)
    wave = np.full(n, -1, dtype=int)
    pairs = cKDTree(slot_xy_m).query_pairs(radius_m, output_type="ndarray") if n > 1 else []
    nbrs: list[list[int]] = [[] for _ in range(n)]
    for a, b in pairs:
        nbrs[a].append(int(b))
        nbrs[b].append(int(a))
    for i in range(n):
        used = {wave[j] for j in nbrs[i] if wave[j] >= 0}
        w = 0
        while w in used:
            w += 1
        wave[i] = w
    return wave


def point_in_polygon(xy: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """``(N,)`` bool: points ``(N, 2)`` inside polygon ``(K, 2)`` (even-odd rule)."""
    x, y = xy[:, 0:1], xy[:, 1:2]
    x1, y1 = poly[:, 0][None, :], poly[:, 1][None, :]
    x2, y2 = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    cond = (y1 > y) != (y2 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = (x2 - x1) * (y - y1) / (y2 - y1) + x1
    crossings = cond & (x < xint)
    return np.asarray(crossings.sum(axis=1) % 2 == 1)


def _preflight() -> tuple[Any, Any] | None:
    """``(static_checks, live_checks)`` of ``showctl.preflight``, or None while it is missing."""
    try:
        from showctl.preflight import live_checks, static_checks  # type: ignore[attr-defined]
    except ImportError:
        return None
    return static_checks, live_checks


def _metrics() -> Any | None:
    try:
        from showctl.metrics import compute_metrics
    except ImportError:
        return None
    return compute_metrics


class Flight:
    """One flight of ``show`` over ``fleet``; :meth:`run` does it all.

    Parameters
    ----------
    show
        A loaded :class:`showctl.show.Show`.
    fleet
        An open :class:`Fleet` (closed by the caller).
    config
        :class:`FlyConfig`.
    abort
        An :class:`AbortSignal` (installed by :meth:`run` when in the main thread).
    """

    def __init__(
        self, show: Any, fleet: Fleet, config: FlyConfig, abort: AbortSignal | None = None
    ) -> None:
        self.show = show
        self.fleet = fleet
        self.cfg = config
        self.abort = abort or AbortSignal()
        self.echo = config.echo
        self.n = int(show.n)
        self.dt = 1.0 / config.rate_hz
        self.keys: list[Key] = []
        self.origin: GeoOrigin | None = show.origin
        self.phase = np.full(self.n, PENDING, dtype=int)
        self.lift = np.array([0.0, 0.0, float(show.altitude_m)])
        self.anchored = bool(config.anchoring)  # set from the controller once it is built
        h0 = np.asarray(show.reference.h(0.0), dtype=float)
        self.start_m = np.asarray(show.initial_enu_m, dtype=float).copy()
        self.start_m[:, 2] = float(show.altitude_m) + h0[:, 2]
        self.rho_min = float(show.controller.avoidance.rho_min)
        self.texts_seen: set[tuple[Key, str]] = set()
        self.events: list[str] = []
        self.loop_periods_s: list[float] = []
        self.min_distance_m = math.inf
        self._log_rows: list[np.ndarray] = []
        self._cmd_sent: dict[tuple[Key, int], float] = {}
        self.backend: FleetBackend | None = None
        self.hold_backend: FleetBackend | None = None
        self.ground_z = np.zeros(self.n)
        self.landing_reason: dict[int, str] = {}
        self.report = FlyReport()
        self.armed_any = False
        self.phase_at_end_show = np.zeros(0, dtype=bool)
        self.loop_work_s: list[float] = []
        self.max_position_age_s = 0.0
        self.geofence_land_all = False
        fleet.on_text = self._on_text
        fleet.on_refusal = self._on_refusal

    # --- helpers ----------------------------------------------------------------------------
    def _on_text(self, v: Vehicle, st: StatusText) -> None:
        key = (v.key, st.text)
        if key in self.texts_seen:
            return
        self.texts_seen.add(key)
        if st.severity <= 4 or st.text.startswith(("PreArm", "Arm", "Failsafe")):
            self._say(f"{_words(v)}: {st.text}")

    def _on_refusal(self, v: Vehicle, command: int, result: int) -> None:
        """A COMMAND_ACK refusal, in words, once per (vehicle, command, result)."""
        key = (v.key, f"ack {command} {result}")
        if key in self.texts_seen or command == 511:  # interval refusals are handled quietly
            return
        self.texts_seen.add(key)
        self._say(f"{_words(v)}: {msgs.command_name(command)} {msgs.result_text(result)}")

    def _say(self, text: str) -> None:
        self.events.append(text)
        self.echo(text)

    def _vehicle(self, k: int | np.integer) -> Vehicle:
        return self.fleet.vehicles[self.keys[int(k)]]

    def _sleep_until(self, t: float) -> None:
        """Poll the fleet until clock time ``t`` (reading sockets while waiting).

        Short waits keep each batch of packets small, so the next tick starts on time.
        """
        while True:
            left = t - self.fleet.clock()
            if left <= 0.0005:
                return
            self.fleet.poll(min(left, 0.005))

    def command_all(
        self,
        keys: Sequence[Key],
        build: Callable[[Key, int], Any],
        cmd: int,
        *,
        pump: Callable[[], None] | None = None,
    ) -> dict[Key, int | None]:
        """Send a command to every vehicle in ``keys`` and collect COMMAND_ACKs with retries.

        ``build(key, confirmation)`` makes the message. Unacknowledged commands are re-sent
        (confirmation incremented) after ``command_timeout_s``, up to ``command_retries``
        times; ``pump`` runs every poll (e.g. to keep a setpoint stream alive).

        Returns
        -------
        dict
            key -> MAV_RESULT, or None when no ack came.
        """
        fleet = self.fleet
        result: dict[Key, int | None] = {k: None for k in keys}
        pending = list(keys)
        for attempt in range(self.cfg.command_retries + 1):
            sent_at = fleet.clock()
            for k in pending:
                fleet.vehicles[k].acks.pop(cmd, None)
                fleet.send(k, build(k, attempt))
            deadline = sent_at + self.cfg.command_timeout_s
            while pending and fleet.clock() < deadline:
                fleet.poll(0.01)
                if pump is not None:
                    pump()
                still = []
                for k in pending:
                    ack = fleet.vehicles[k].acks.get(cmd)
                    if ack is not None and ack[1] >= sent_at and ack[0] != 5:  # 5: in progress
                        result[k] = ack[0]
                    else:
                        still.append(k)
                pending = still
            if not pending:
                break
        return result

    # --- 1. discover --------------------------------------------------------------------------
    def discover(self) -> list[Key]:
        """Wait for the show's vehicles (their sysids, or any N vehicles); return the keys heard."""
        cfg, fleet = self.cfg, self.fleet
        wanted = [(d.network, d.sysid) for d in self.show.drones if d.sysid is not None]
        n_free = self.n - len(wanted)
        self._say(
            f"waiting for {self.n} vehicles on "
            + ", ".join(net.describe() for net in fleet.networks)
        )
        deadline = fleet.clock() + cfg.discover_timeout_s
        settle = None
        while True:
            fleet.poll(0.05)
            self._check_signing()
            heard = {k for k, v in fleet.vehicles.items() if np.isfinite(v.heartbeat_t_s)}
            missing = [k for k in wanted if k not in heard]
            others = [k for k in heard if k not in wanted]
            if not missing and len(others) >= n_free:
                # give stragglers a moment so a spare vehicle does not steal a slot by timing
                settle = settle if settle is not None else fleet.clock() + 0.3
                if fleet.clock() >= settle:
                    break
            if self.abort.level:
                raise AbortedError("aborted while discovering vehicles; nothing was armed")
            if fleet.clock() > deadline:
                self._check_signing(final=True)
                parts = []
                if missing:
                    names = ", ".join(
                        f"sysid {s}" + (f" (network {n})" if n else "") for n, s in missing
                    )
                    parts.append(f"no HEARTBEAT from {names}")
                if len(others) < n_free:
                    parts.append(
                        f"heard {len(others)} of the {n_free} vehicles without a fixed sysid"
                        + (
                            f" ({', '.join(f'sysid {s}' for _, s in sorted(others))})"
                            if others
                            else ""
                        )
                    )
                raise LinkError(
                    f"discovery timed out after {cfg.discover_timeout_s:g} s: "
                    + "; ".join(parts)
                    + "; nothing was armed"
                )
        bad = [k for k in heard if fleet.vehicles[k].strategy.name == "unknown"]
        if bad:
            names = ", ".join(
                f"sysid {k[1]} (autopilot {fleet.vehicles[k].autopilot})" for k in bad
            )
            raise LinkError(
                f"unsupported autopilot on {names}: fly knows PX4 and ArduPilot "
                "(use --flavor to force one)"
            )
        return sorted(heard)

    def _check_signing(self, final: bool = False) -> None:
        for net in self.fleet.networks:
            c = net.counters
            heard = {s for (n, s), v in self.fleet.vehicles.items() if n == net.index}
            for sysid, cnt in c.bad_signature.items():
                if sysid not in heard and (cnt >= 3 or final):
                    raise LinkError(
                        f"sysid {sysid} (network {net.index}): its packets fail the MAVLink 2 "
                        "signature check: wrong --signing-key? nothing was armed"
                    )
            for sysid, cnt in c.unsigned_while_signing.items():
                if sysid not in heard and (cnt >= 3 or final):
                    raise LinkError(
                        f"sysid {sysid} (network {net.index}) sends unsigned packets but "
                        "--signing-key was given: set up signing on the vehicle; nothing was armed"
                    )
            for sysid, cnt in c.signed_without_key.items():
                if cnt >= 3 or final:
                    raise LinkError(
                        f"sysid {sysid} (network {net.index}) signs its packets (MAVLink 2 "
                        "signing): give its key with --signing-key; nothing was armed"
                    )

    # --- 2. telemetry -------------------------------------------------------------------------
    def request_telemetry(self, keys: Sequence[Key]) -> None:
        """Ask each vehicle for the messages the loop needs at their rates; switch off others."""
        fleet = self.fleet
        refused: set[Key] = set()
        by_strategy: dict[str, list[Key]] = {}
        for k in keys:
            by_strategy.setdefault(fleet.vehicles[k].strategy.name, []).append(k)
        for group in by_strategy.values():
            strat = fleet.vehicles[group[0]].strategy
            reqs = strat.telemetry(self.cfg.rate_hz)
            # first cut the unasked flood (fire and forget, twice: a lost one only costs CPU)
            for _ in range(2):
                for req in (r for r in reqs if r.rate_hz <= 0):
                    for k in group:
                        fleet.send(k, msgs.set_message_interval(k[1], req.message_id, 0))
                    fleet.poll(0.0)
                end = fleet.clock() + 0.2
                while fleet.clock() < end:
                    fleet.poll(0.02)
            # then what the loop needs, each acknowledged (retried)
            for req in (r for r in reqs if r.rate_hz > 0):
                res = self.command_all(group, _interval_builder(req.message_id, req.rate_hz), 511)
                refused |= {k for k, r in res.items() if r not in (0,)}
        for k in refused:
            v = fleet.vehicles[k]
            if v.strategy.name != "ardupilot":
                continue
            self._say(f"{_words(v)}: SET_MESSAGE_INTERVAL refused, using REQUEST_DATA_STREAM")
            for stream, rate in ARDUPILOT_DATA_STREAMS:
                hz = int(round(self.cfg.rate_hz)) if rate == 0 else rate
                fleet.send(k, msgs.request_data_stream(k[1], stream, hz))

    # --- 3/4. origin, offsets, assignment ----------------------------------------------------
    def _wait_positions(self, keys: Sequence[Key], need_local: bool) -> None:
        """Wait (bounded by ``position_timeout_s``) until every vehicle has a global (and local)
        position; on timeout the live checks give the reasons."""
        fleet, cfg = self.fleet, self.cfg
        deadline = fleet.clock() + cfg.position_timeout_s
        last_note = -math.inf
        next_offsets = -math.inf
        while True:
            fleet.poll(0.05)
            if self.origin is not None and fleet.clock() >= next_offsets:
                fleet.update_offsets(self.origin)
                next_offsets = fleet.clock() + 0.5
            waiting = []
            for k in keys:
                v = fleet.vehicles[k]
                if fleet.geodetic(k) is None or (need_local and v.offset_show_m is None):
                    waiting.append(v)
            if not waiting:
                return
            if self.abort.level:
                raise AbortedError("aborted while waiting for positions; nothing was armed")
            now = fleet.clock()
            if now > deadline:
                self._refuse_from_live_checks(keys)
                names = ", ".join(f"{_words(v)} (GPS fix {v.gps_fix_type})" for v in waiting[:10])
                raise SafetyError(
                    f"refusing to arm: no position estimate within {cfg.position_timeout_s:g} s "
                    f"from {names}"
                )
            if now - last_note > 5.0:
                last_note = now
                self._say(
                    f"waiting for a position estimate from {len(waiting)} vehicle(s): "
                    + ", ".join(_words(v) for v in waiting[:8])
                )

    def _origin_from_vehicles(self, keys: Sequence[Key]) -> GeoOrigin:
        """A show origin from the vehicles when the show has none (see module doc).

        The vehicles' placement is fitted to the start slots by a translation: the candidates put
        the lowest-sysid vehicle on each slot near where the centroids say it belongs (or the
        first fixed-sysid drone's vehicle on its slot); the one whose optimal assignment has the
        smallest total distance wins.
        """
        fleet = self.fleet
        slots = np.asarray(self.show.initial_enu_m, dtype=float)[:, :2]
        geo = np.array([fleet.geodetic(k) for k in keys], dtype=float)
        anchor = geo[0]
        tmp = GeoOrigin(float(anchor[0]), float(anchor[1]), float(anchor[2]), 0.0)
        rel = tmp.geodetic_to_show(geo[:, 0], geo[:, 1], geo[:, 2])[:, :2]
        fixed = [i for i, d in enumerate(self.show.drones) if d.sysid is not None]
        key0 = (
            (self.show.drones[fixed[0]].network, self.show.drones[fixed[0]].sysid)
            if fixed
            else None
        )
        if key0 is not None and key0 in keys:
            best_shift = slots[fixed[0]] - rel[list(keys).index(key0)]
        else:
            guess = slots.mean(axis=0) - rel.mean(axis=0) if len(keys) == len(slots) else None
            if guess is not None:
                near = cKDTree(slots).query(rel[0] + guess, k=min(8, len(slots)))[1]
                cands = [guess] + [slots[j] - rel[0] for j in np.atleast_1d(near)]
            else:
                cands = [slots[j] - rel[0] for j in range(len(slots))]
            best, best_shift = math.inf, cands[0]
            for shift in cands:
                _, dist = assign_by_distance(rel + shift, slots)
                if dist.sum() < best:
                    best, best_shift = float(dist.sum()), shift
            self._poll_now()
        # origin = anchor position minus its slot, i.e. the anchor frame shifted by -shift
        o = tmp.show_to_geodetic(np.array([-best_shift[0], -best_shift[1], 0.0]))
        self._say(
            "the show has no origin: using the vehicles' own placement (origin "
            f"{float(o[0]):.7f}, {float(o[1]):.7f}, {float(anchor[2]):.1f} m, heading 0)"
        )
        return GeoOrigin(float(o[0]), float(o[1]), float(anchor[2]), 0.0)

    def _poll_now(self) -> None:
        """Drain the sockets once (between long computations, so states stay fresh)."""
        self.fleet.poll(0.0)

    def assign(self, heard: Sequence[Key]) -> list[Key]:
        """Map show drones to vehicles (sysid or optimal assignment); check slot tolerance."""
        fleet, show = self.fleet, self.show
        if self.origin is None:
            self.origin = self._origin_from_vehicles(heard)
        origin = self.origin
        keys: list[Key | None] = [None] * self.n
        for i, d in enumerate(show.drones):
            if d.sysid is not None:
                keys[i] = (d.network, d.sysid)
        free_slots = [i for i in range(self.n) if keys[i] is None]
        taken = {k for k in keys if k is not None}
        free_vehicles = [k for k in heard if k not in taken]
        pos = {}
        for k in heard:
            g = fleet.geodetic(k)
            assert g is not None
            pos[k] = origin.geodetic_to_show(*g)
        slots = np.asarray(show.initial_enu_m, dtype=float)
        if free_slots:
            vxy = np.array([pos[k][:2] for k in free_vehicles])
            idx, _ = assign_by_distance(vxy, slots[free_slots, :2])
            for s, vi in zip(free_slots, idx, strict=True):
                keys[s] = free_vehicles[vi]
        out = [k for k in keys if k is not None]
        if len(out) != self.n:
            raise LinkError(f"only {len(out)} of {self.n} drones have a vehicle; nothing was armed")
        return out

    # --- 5. checks --------------------------------------------------------------------------
    def statuses(self) -> list[VehicleStatus]:
        """Snapshots of the assigned vehicles in drone order."""
        return [self.fleet.status(k, self.origin) for k in self.keys]

    def _refuse_from_live_checks(self, keys: Sequence[Key]) -> None:
        """Raise SafetyError with the live checks' findings for ``keys`` (if there are any)."""
        pre = _preflight()
        if pre is None:
            return
        _, live_checks = pre
        statuses = [self.fleet.status(k, self.origin) for k in keys]
        if len(keys) == self.n and self.keys:
            findings = live_checks(self.show, statuses, np.arange(self.n))
        else:  # before the assignment: the slot check means nothing yet
            findings = [f for f in live_checks(self.show, statuses, None) if f.check != "slot"]
        if findings:
            raise SafetyError("refusing to arm: " + "; ".join(f.message for f in findings[:20]))

    def live_checks(self) -> None:
        """Static and live checks via ``showctl.preflight``; any finding refuses to arm."""
        pre = _preflight()
        if pre is None:
            self._say("warning: showctl.preflight is not available; live checks skipped")
            return
        static_checks, live_checks = pre
        report = static_checks(self.show)
        end = self.fleet.clock() + 0.3  # fresh states for the snapshot
        while self.fleet.clock() < end:
            self.fleet.poll(0.02)
        problems = [f.message for f in getattr(report, "findings", [])]
        if not getattr(report, "passed", not problems):
            raise SafetyError(
                "refusing to arm: the show fails its static checks: " + "; ".join(problems[:10])
            )
        findings = live_checks(self.show, self.statuses(), np.arange(self.n))
        if findings:
            raise SafetyError("refusing to arm: " + "; ".join(f.message for f in findings[:20]))

    # --- setpoint helpers ------------------------------------------------------------------
    def _hold_target_setpoints(self, targets: np.ndarray, climb: np.ndarray) -> Setpoints:
        """Velocity setpoints steering towards ``targets`` (show frame, lifted)."""
        assert self.hold_backend is not None
        pos, vel = self.hold_backend.states()
        err = targets - pos
        lim = self.show.limits
        v_up = min(
            self.cfg.climb_speed_m_s,
            float(lim.max_vertical_speed_m_s),
            float(self.show.safety.max_vertical_speed_m_s),
        )
        v_xy_max = min(2.0, float(lim.max_horizontal_speed_m_s))
        v = np.zeros((self.n, 3))
        v[:, :2] = 0.8 * err[:, :2]
        nrm = np.linalg.norm(v[:, :2], axis=1, keepdims=True)
        v[:, :2] *= np.minimum(1.0, v_xy_max / np.maximum(nrm, 1e-9))
        low = (pos[:, 2] - self.ground_z) < float(self.show.safety.min_nav_altitude_m)
        v[low & climb, :2] = 0.0  # no sideways motion close to the ground while climbing
        v[:, 2] = np.clip(1.0 * err[:, 2], -v_up, v_up)
        v = np.nan_to_num(v)
        return Setpoints(np.zeros((self.n, 3)), v, None)

    def _stream(self, sp: Setpoints, mask: np.ndarray) -> None:
        assert self.hold_backend is not None
        self.hold_backend.enabled = mask
        self.hold_backend.send(sp)

    # --- 6. arm and take off -----------------------------------------------------------------
    def arm_and_takeoff(self) -> None:
        """Arm wave by wave, take off to the start positions, wait until all hold there."""
        fleet, cfg = self.fleet, self.cfg
        assert self.origin is not None
        heading = self.origin.heading_deg
        self.hold_backend = FleetBackend(
            fleet, self.keys, heading, kind="velocity", stale_s=cfg.stale_s
        )
        strat = [self._vehicle(k).strategy for k in range(self.n)]
        pos0, _ = self.hold_backend.states()
        self.ground_z = pos0[:, 2].copy()
        waves = takeoff_waves(self.start_m[:, :2], 2.0 * self.rho_min)
        n_waves = int(waves.max()) + 1 if self.n else 0
        if n_waves > 1:
            self._say(
                f"takeoff in {n_waves} waves (start slots closer than {2 * self.rho_min:g} m)"
            )
        fleet.freeze_offsets(self.keys)
        t_start = fleet.clock()
        deadline = t_start + cfg.ready_timeout_s
        next_arm = np.full(self.n, -math.inf)
        stream_since = np.full(self.n, math.inf)
        mode_sent = np.full(self.n, -math.inf)
        takeoff_sent = np.full(self.n, -math.inf)
        arm_tries = np.zeros(self.n, dtype=int)
        lost_cmd_t = np.full(self.n, -math.inf)
        last_progress = -math.inf
        wave = 0
        next_tick = fleet.clock()
        while True:
            now = fleet.clock()
            if self.abort.level:
                raise AbortedError("aborted during takeoff")
            if now > deadline and (self.phase < CLIMB).any():
                waiting = [
                    f"{self._vehicle(k).name()} ({_PHASE_NAMES[self.phase[k]]})"
                    for k in np.flatnonzero(self.phase < CLIMB)[:10]
                ]
                raise SafetyError(
                    f"not ready within {cfg.ready_timeout_s:g} s: " + ", ".join(waiting)
                )
            pos, vel = self.hold_backend.states()
            age = self.hold_backend.age_s
            lost = (age > cfg.lost_s) & (self.phase >= ARMING) & (self.phase != LOST)
            for j in np.flatnonzero(lost):
                self.phase[j] = LOST
                self._say(
                    f"drone {j + 1} ({self._vehicle(j).name()}): no position for "
                    f"{age[j]:.1f} s during takeoff: lost, commanding it to land"
                )
            for j in np.flatnonzero((self.phase == LOST) & (now - lost_cmd_t > 1.0)):
                self._land_one(j)
                lost_cmd_t[j] = now
            if (self.phase == LOST).all():
                raise LinkError("lost telemetry from every vehicle during takeoff")
            # wave gating: a wave may start when every earlier-wave drone is above nav altitude
            in_wave = waves == wave
            if wave < n_waves and (self.phase[in_wave] >= CLIMB).all():
                above = (pos[in_wave, 2] - self.ground_z[in_wave]) >= min(
                    float(self.show.safety.min_nav_altitude_m), 0.8 * float(self.show.altitude_m)
                )
                if above.all():
                    wave += 1
            active_wave = waves <= wave
            for k in range(self.n):
                st, v = strat[k], self._vehicle(k)
                ph = self.phase[k]
                if ph == PENDING and active_wave[k]:
                    if st.offboard_before_arming and not st.is_offboard(v.custom_mode):
                        if now - mode_sent[k] > 1.0:
                            main, sub = st.offboard_mode
                            fleet.send(self.keys[k], msgs.set_mode(v.sysid, main, sub))
                            mode_sent[k] = now
                        continue
                    if st.stream_before_offboard_s > 0 and not np.isfinite(stream_since[k]):
                        stream_since[k] = now
                    if (
                        st.stream_before_offboard_s > 0
                        and now - stream_since[k] < st.stream_before_offboard_s
                    ):
                        continue
                    self.phase[k] = ARMING
                if self.phase[k] == ARMING:
                    if v.armed:
                        self.armed_any = True
                        if st.takeoff_by_command:
                            self.phase[k] = TAKEOFF
                        elif st.is_offboard(v.custom_mode):
                            self.phase[k] = CLIMB
                        elif now - mode_sent[k] > 0.5:
                            main, sub = st.offboard_mode
                            fleet.send(self.keys[k], msgs.set_mode(v.sysid, main, sub))
                            mode_sent[k] = now
                    elif now >= next_arm[k]:
                        if arm_tries[k] and v.acks.get(400, (0, 0.0))[0] not in (0,):
                            pass  # the refusal reasons came as STATUSTEXT (printed)
                        fleet.send(self.keys[k], msgs.arm(v.sysid, confirmation=0))
                        arm_tries[k] += 1
                        next_arm[k] = now + cfg.arm_retry_s
                if self.phase[k] == TAKEOFF:
                    climb = float(self.start_m[k, 2] - pos[k, 2])
                    if takeoff_sent[k] < 0 or (
                        now - takeoff_sent[k] > 2.0 and pos[k, 2] - self.ground_z[k] < 0.3
                    ):
                        fleet.send(self.keys[k], msgs.takeoff(v.sysid, max(climb, 1.0)))
                        takeoff_sent[k] = now
                    if pos[k, 2] >= self.start_m[k, 2] - 0.5:
                        self.phase[k] = CLIMB
                if (
                    self.phase[k] == CLIMB
                    and np.linalg.norm(pos[k] - self.start_m[k]) < cfg.start_tolerance_m
                    and np.linalg.norm(vel[k]) < 0.5
                ):
                    self.phase[k] = READY
                if (
                    self.phase[k] == READY
                    and np.linalg.norm(pos[k] - self.start_m[k]) > 2 * cfg.start_tolerance_m
                ):
                    self.phase[k] = CLIMB
            # stream: PX4 before offboard gets a zero stream; climbing vehicles steer to start
            sp = self._hold_target_setpoints(self.start_m, self.phase == CLIMB)
            zero_stream = np.isfinite(stream_since) & (self.phase <= ARMING)
            sp.vel_enu_m_s[zero_stream] = 0.0
            streaming = zero_stream | (self.phase == CLIMB) | (self.phase == READY)
            self._stream(sp, streaming)
            if ((self.phase == READY) | (self.phase == LOST)).all():
                n_ready = int((self.phase == READY).sum())
                self._say(f"{n_ready} of {self.n} vehicles hold their start positions")
                return
            if now - last_progress > 3.0:
                last_progress = now
                counts = {
                    name: int((self.phase == i).sum())
                    for i, name in enumerate(_PHASE_NAMES)
                    if (self.phase == i).any()
                }
                self._say("progress: " + ", ".join(f"{c} {n}" for n, c in counts.items()))
            next_tick += self.dt
            self._sleep_until(next_tick)
            if next_tick < fleet.clock() - self.dt:
                next_tick = fleet.clock()

    # --- 7. the show ----------------------------------------------------------------------------
    def run_show(self, controller: Any) -> None:
        """The show clock: controller, setpoints, LEDs, stale/lost handling, geofence.

        The cyclic garbage collector is paused during the show (collected just before): the
        loop allocates no reference cycles, and a full collection in the middle of a tick would
        be a latency spike for every vehicle.
        """
        gc.collect()
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            self._run_show(controller)
        finally:
            if was_enabled:
                gc.enable()

    def _run_show(self, controller: Any) -> None:
        fleet, cfg, show = self.fleet, self.cfg, self.show
        assert self.origin is not None
        self.backend = FleetBackend(
            fleet, self.keys, self.origin.heading_deg, kind=cfg.setpoint, stale_s=cfg.stale_s
        )
        self.phase[self.phase == READY] = SHOW
        work_s: list[float] = []
        self.loop_work_s = work_s
        self.max_position_age_s = 0.0
        duration = float(show.duration_s)
        t0 = fleet.clock()
        last_tick = None
        next_tick = t0
        lost_cmd_t = np.full(self.n, -math.inf)
        gf = show.safety.geofence
        self._say(f"show started: {duration:g} s at {cfg.rate_hz:g} Hz")
        while True:
            now = fleet.clock()
            t = now - t0
            if last_tick is not None:
                self.loop_periods_s.append(now - last_tick)
            last_tick = now
            if self.abort.level or self.geofence_land_all or t > duration:
                break
            fleet.poll(0.0)
            pos, vel = self.backend.states()
            age = self.backend.age_s
            stale = age > cfg.stale_s
            lost = age > cfg.lost_s
            flying = self.phase == SHOW
            newly_lost = lost & flying
            for k in np.flatnonzero(newly_lost):
                self.phase[k] = LOST
                self._say(
                    f"drone {k + 1} ({self._vehicle(k).name()}): no position for "
                    f"{age[k]:.1f} s: lost, commanding it to land; avoiding its "
                    "predicted position"
                )
            for k in np.flatnonzero((self.phase == LOST) & (now - lost_cmd_t > 1.0)):
                self._land_one(k)
                lost_cmd_t[k] = now
            if gf is not None:
                self._geofence(pos, ~stale & (self.phase == SHOW))
            active = (self.phase == SHOW) & ~stale
            sp = controller.step(t, pos - self.lift, vel, self.dt, active=active)
            if stale.any():  # stale: told to stop where it is, not to go on at its last velocity
                hold = stale[:, None]
                sp = Setpoints(
                    np.where(hold, 0.0, sp.accel_enu_m_s2),
                    np.where(hold, 0.0, sp.vel_enu_m_s),
                    sp.rgb,
                )
            self.backend.enabled = self.phase == SHOW
            if sp.rgb is None and show.lights is not None:
                sp = Setpoints(sp.accel_enu_m_s2, sp.vel_enu_m_s, show.lights.rgb(t))
            self.backend.send(sp)
            self._log(t, sp, pos, vel, age)
            work_s.append(fleet.clock() - now)
            live = self.phase == SHOW
            if live.any():
                self.max_position_age_s = max(self.max_position_age_s, float(age[live].max()))
            next_tick += self.dt
            self._sleep_until(next_tick)
            if next_tick < fleet.clock() - self.dt:  # overrun: do not try to catch up
                next_tick = fleet.clock()

    def _geofence(self, pos: np.ndarray, check: np.ndarray) -> None:
        gf = self.show.safety.geofence
        out = np.zeros(self.n, dtype=bool)
        if gf.polygon_enu_m is not None:
            out |= ~point_in_polygon(pos[:, :2], np.asarray(gf.polygon_enu_m, float))
        if gf.ceiling_m is not None:
            out |= pos[:, 2] > float(gf.ceiling_m)
        out &= check
        if not out.any():
            return
        names = ", ".join(f"drone {k + 1}" for k in np.flatnonzero(out))
        if self.show.safety.geofence_action == "land-all":
            self._say(f"geofence breach by {names}: landing all")
            self.geofence_land_all = True
            return
        for k in np.flatnonzero(out):
            self._say(f"geofence breach by drone {k + 1} ({self._vehicle(k).name()}): landing it")
            self.landing_reason[int(k)] = "geofence"
            self._land_one(int(k))

    def _land_one(self, k: int | np.integer) -> None:
        k = int(k)
        v = self._vehicle(k)
        st = v.strategy
        rtl = self.show.safety.landing == "rtl" and self.landing_reason.get(k) != "geofence"
        key = self.keys[k]
        if st.land_by_mode:
            main, sub = st.rtl_mode if rtl else st.land_mode
            self.fleet.send(key, msgs.set_mode(v.sysid, main, sub))
        else:
            self.fleet.send(key, msgs.return_to_launch(v.sysid) if rtl else msgs.land(v.sysid))
        if self.phase[k] in (SHOW, CLIMB, READY, TAKEOFF):
            self.phase[k] = LANDING

    # --- 8. land and wait for disarm ------------------------------------------------------------
    def land_all(self, immediate: bool = False) -> None:
        """Hold (unless ``immediate``), then land everything in the air, disarm what is on the
        ground, keep streaming to vehicles until they are seen landing, wait for disarm."""
        fleet, cfg = self.fleet, self.cfg
        if not self.keys:
            return
        assert self.origin is not None
        if self.hold_backend is None:
            self.hold_backend = FleetBackend(
                fleet, self.keys, self.origin.heading_deg, kind="velocity", stale_s=cfg.stale_s
            )
        hb = self.hold_backend
        level0 = self.abort.level
        t_hold_end = fleet.clock() + (0.0 if immediate else cfg.hold_s)
        in_air = np.array([self._vehicle(k).armed for k in range(self.n)])
        streamable = in_air & np.isin(
            self.phase, (CLIMB, READY, SHOW, LANDING, TAKEOFF, ARMING, PENDING)
        )
        # hold: fresh zero-velocity setpoints to everyone we were streaming to
        while fleet.clock() < t_hold_end:
            if self.abort.level > max(level0, 1):
                self._say("second Ctrl-C: landing now")
                break
            fleet.poll(0.0)
            hb.enabled = streamable & (self.phase != LANDING)
            hb.hold()
            self._sleep_until(fleet.clock() + self.dt)
        deadline = fleet.clock() + cfg.land_timeout_s
        last_cmd = np.full(self.n, -math.inf)
        last_note = -math.inf
        while True:
            fleet.poll(0.0)
            now = fleet.clock()
            pending_mode = np.zeros(self.n, dtype=bool)
            armed = np.zeros(self.n, dtype=bool)
            for k in range(self.n):
                v = self._vehicle(k)
                armed[k] = v.armed
                if not v.armed:
                    self.phase[k] = DOWN if self.phase[k] != PENDING else PENDING
                    continue
                on_ground = self.phase[k] in (PENDING, ARMING) or (
                    v.landed_state == 1 and self.phase[k] not in (SHOW, LANDING, LOST, CLIMB)
                )
                landing = v.strategy.is_landing(v.custom_mode)
                if on_ground and not landing:
                    if now - last_cmd[k] > 1.0:
                        fleet.send(self.keys[k], msgs.disarm(v.sysid))
                        last_cmd[k] = now
                    continue
                if not landing:
                    pending_mode[k] = True
                    if now - last_cmd[k] > 1.0:
                        self._land_one(k)
                        last_cmd[k] = now
                elif self.phase[k] != LOST:
                    self.phase[k] = LANDING
            # until the HEARTBEAT shows the landing mode, keep a fresh (zero) setpoint stream
            hb.enabled = pending_mode & (self.phase != LOST)
            if hb.enabled.any():
                hb.hold()
            lost = self.phase == LOST
            if not (armed & ~lost).any():
                if (armed & lost).any():
                    names = ", ".join(self._vehicle(k).name() for k in np.flatnonzero(armed & lost))
                    self._say(f"all reachable vehicles disarmed; lost, last seen armed: {names}")
                else:
                    self._say("all vehicles disarmed")
                return
            if now > deadline:
                names = ", ".join(self._vehicle(k).name() for k in np.flatnonzero(armed))
                raise LinkError(f"still armed after {cfg.land_timeout_s:g} s: {names}")
            if now - last_note > 5.0:
                last_note = now
                self._say(f"landing: {int(armed.sum())} still armed")
            self._sleep_until(now + self.dt)

    # --- logs and report ---------------------------------------------------------------------
    def _log(
        self, t: float, sp: Setpoints, pos: np.ndarray, vel: np.ndarray, age: np.ndarray
    ) -> None:
        h = np.asarray(self.show.reference.h(t), float) + self.lift
        rgb = np.asarray(sp.rgb, float) if sp.rgb is not None else np.full((self.n, 3), np.nan)
        row = np.concatenate(
            [
                np.full((self.n, 1), t),
                np.arange(1, self.n + 1)[:, None].astype(float),
                sp.vel_enu_m_s,
                sp.accel_enu_m_s2,
                pos,
                vel,
                h,
                age[:, None],
                self.phase[:, None].astype(float),
                rgb,
            ],
            axis=1,
        )
        self._log_rows.append(row)

    _LOG_COLUMNS = (
        "t_s",
        "drone",
        "cmd_vel_e_m_s",
        "cmd_vel_n_m_s",
        "cmd_vel_u_m_s",
        "cmd_acc_e_m_s2",
        "cmd_acc_n_m_s2",
        "cmd_acc_u_m_s2",
        "pos_e_m",
        "pos_n_m",
        "pos_u_m",
        "vel_e_m_s",
        "vel_n_m_s",
        "vel_u_m_s",
        "ref_e_m",
        "ref_n_m",
        "ref_u_m",
        "position_age_s",
        "phase",
        "led_r",
        "led_g",
        "led_b",
    )

    def write_logs(self) -> None:
        """``fly_log.csv`` and ``fly_log.npz`` (commanded vs measured, show frame ENU, lifted)."""
        if self.cfg.log_dir is None or not self._log_rows:
            return
        d = Path(self.cfg.log_dir)
        d.mkdir(parents=True, exist_ok=True)
        data = np.stack(self._log_rows)  # (T, N, C)
        with atomic_output(d / "fly_log.npz", "wb") as fb:
            np.savez_compressed(fb, data=data, columns=np.array(self._LOG_COLUMNS))
        with atomic_output(d / "fly_log.csv", "w") as f:
            w = csv.writer(f)
            w.writerow(self._LOG_COLUMNS)
            for row in data.reshape(-1, data.shape[2]):
                w.writerow([f"{x:.4f}" if np.isfinite(x) else "" for x in row])

    def build_report(self, outcome: str) -> dict[str, Any]:
        """The report: metrics from telemetry, loop period p50/p99, losses, per-vehicle error."""
        rep: dict[str, Any] = {"outcome": outcome, "show": self.show.name, "drones": self.n}
        rep["vehicles"] = [
            {
                "drone": i + 1,
                "network": k[0],
                "sysid": k[1],
                "autopilot": self.fleet.vehicles[k].strategy.name,
                "phase": _PHASE_NAMES[self.phase[i]],
            }
            for i, k in enumerate(self.keys)
        ]
        per = np.array(self.loop_periods_s) if self.loop_periods_s else np.array([np.nan])
        rep["loop_period_p50_ms"] = float(np.nanpercentile(per, 50) * 1e3)
        rep["loop_period_p99_ms"] = float(np.nanpercentile(per, 99) * 1e3)
        rep["loop_period_max_ms"] = float(np.nanmax(per) * 1e3)
        work = np.array(self.loop_work_s) if self.loop_work_s else np.array([np.nan])
        rep["loop_work_p50_ms"] = float(np.nanpercentile(work, 50) * 1e3)
        rep["loop_work_p99_ms"] = float(np.nanpercentile(work, 99) * 1e3)
        rep["max_position_age_s"] = self.max_position_age_s
        rep["rate_hz"] = self.cfg.rate_hz
        rep["anchored"] = self.anchored
        rep["messages_received"] = self.fleet.messages_received()
        rep["messages_lost"] = self.fleet.messages_lost()
        rep["messages_sent"] = int(sum(n.counters.sent for n in self.fleet.networks))
        rep["events"] = self.events[-200:]
        if self._log_rows:
            data = np.stack(self._log_rows)
            t = data[:, 0, 0]
            pos, ref = data[:, :, 8:11], data[:, :, 14:17]
            fresh = data[:, :, 17] <= self.cfg.stale_s
            err = pos - ref
            anchored = self.anchored  # as flown (fly anchors by default, whatever the file says)
            if not anchored:  # consensus only: error relative to the formation's mean offset
                err = err - np.nanmean(
                    np.where(fresh[..., None], err, np.nan), axis=1, keepdims=True
                )
            e = np.linalg.norm(err, axis=2)
            e = np.where(fresh, e, np.nan)
            with np.errstate(all="ignore"):
                rep["per_vehicle_max_error_m"] = [
                    None if not np.isfinite(x) else float(x) for x in np.nanmax(e, axis=0)
                ]
            last = -1
            dev = pos[last] - ref[last]
            ok = np.isfinite(dev).all(axis=1) & (self.phase_at_end_show)
            if ok.sum() >= 2:
                dd = dev[ok]
                rep["final_formation_error_m"] = float(
                    np.max(np.linalg.norm(dd[:, None] - dd[None, :], axis=2))
                )
            else:
                rep["final_formation_error_m"] = None
            rep["min_inter_drone_distance_m"] = _min_pair_distance(pos, fresh)
            rep["collisions"] = int(_count_collisions(pos, fresh, self.rho_min))
            rep["steps"] = int(len(t))
            rep["dt_s"] = self.dt
            compute = _metrics()
            ok = self.phase_at_end_show
            if compute is not None and ok.sum() >= 2:
                # the metrics contract over the drones that flew the whole show (a lost or
                # geofenced drone is reported in events and per-vehicle errors instead)
                acc = data[:, :, 5:8]
                m = compute(
                    t,
                    pos[:, ok] - self.lift,
                    ref[:, ok] - self.lift,
                    rho_min_m=self.rho_min,
                    accel_enu_m_s2=acc[:, ok],
                    formation_tolerance_m=float(self.show.safety.formation_tolerance_m),
                    anchored=anchored,
                )
                rep["metrics_drones"] = [int(i) + 1 for i in np.flatnonzero(ok)]
                all_min = rep["min_inter_drone_distance_m"]
                all_collisions = rep["collisions"]
                for k2, v2 in dict(m).items():
                    if k2 in ("steps", "dt_s", "drones"):
                        continue
                    rep[k2] = v2
                # the safety figures keep every vehicle that was fresh, a lost or geofenced one
                # included: the contract's (finishers only, within-step) may only tighten them
                if all_min is not None:
                    sub = rep.get("min_inter_drone_distance_m")
                    rep["min_inter_drone_distance_m"] = (
                        all_min if sub is None else min(all_min, sub)
                    )
                rep["collisions"] = max(int(all_collisions), int(rep.get("collisions") or 0))
        return rep

    # --- the whole thing ------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Discover, check, arm, take off, fly, land; returns the report (also on abort)."""
        with self.abort.installed():
            return self._run()

    def _run(self) -> dict[str, Any]:
        try:
            controller = self._prepare()
        except ShowctlError as exc:  # refused before arming: nothing flew
            self._finish(
                {
                    "outcome": f"refused: {exc}",
                    "show": self.show.name,
                    "drones": self.n,
                    "events": self.events[-200:],
                }
            )
            raise
        outcome = "completed"
        try:
            self.arm_and_takeoff()
            self.run_show(controller)
            self.phase_at_end_show = self.phase == SHOW
            if self.abort.level:
                outcome = "aborted"
                self._say(
                    "abort: all vehicles hold, then land"
                    if self.abort.level == 1
                    else "abort: landing now"
                )
            elif self.geofence_land_all:
                outcome = "geofence: all landed"
            self.land_all(immediate=self.abort.level >= 2 or self.geofence_land_all)
        except ShowctlError as exc:
            outcome = "aborted" if isinstance(exc, AbortedError) else f"failed: {exc}"
            if isinstance(exc, AbortedError):
                self._say("abort: all vehicles hold, then land")
            else:
                self._say(f"error: {exc}; landing everything")
            if len(self.phase_at_end_show) != self.n:
                self.phase_at_end_show = self.phase == SHOW
            if self.armed_any or any(self.fleet.vehicles[k].armed for k in self.keys):
                self.land_all(immediate=self.abort.level >= 2)
            rep = self.build_report(outcome)
            self._finish(rep)
            if isinstance(exc, AbortedError):
                raise AbortedError(f"aborted by the operator: {self._landed_words()}") from None
            raise
        rep = self.build_report(outcome)
        self._finish(rep)
        if outcome == "aborted":
            raise AbortedError(f"aborted by the operator: {self._landed_words()}")
        if self.geofence_land_all:
            raise SafetyError(f"geofence breach: the show was stopped; {self._landed_words()}")
        return rep

    def _landed_words(self) -> str:
        armed = [self._vehicle(k).name() for k in range(self.n) if self._vehicle(k).armed]
        if not armed:
            return "all vehicles landed and disarmed"
        return "still armed (lost): " + ", ".join(armed)

    def _prepare(self) -> Any:
        """Everything before arming: discovery, telemetry, assignment, checks, confirmation."""
        cfg, fleet = self.cfg, self.fleet
        heard = self.discover()
        self.request_telemetry(heard)
        self._wait_positions(heard, need_local=False)
        self.keys = self.assign(heard)
        self._say(
            "assignment: "
            + ", ".join(
                f"drone {i + 1} -> {fleet.vehicles[k].name()} ({fleet.vehicles[k].strategy.name})"
                for i, k in enumerate(self.keys[:12])
            )
            + (" ..." if self.n > 12 else "")
        )
        self._wait_positions(self.keys, need_local=True)
        from showctl.control import FormationController

        controller = FormationController.from_show(self.show, anchoring=cfg.anchoring, dt_s=self.dt)
        self.anchored = bool(np.any(np.asarray(controller.params.pin) > 0))
        self.live_checks()
        if not cfg.yes:
            ask = cfg.confirm
            question = f"arm {self.n} vehicles and fly '{self.show.name}'?"
            if ask is None or not ask(question):
                raise AbortedError("not confirmed; nothing was armed")
        return controller

    def _finish(self, rep: dict[str, Any]) -> None:
        self.write_logs()
        self.report.data = rep
        if self.cfg.json_out is not None:
            Path(self.cfg.json_out).parent.mkdir(parents=True, exist_ok=True)
            write_json(self.cfg.json_out, rep)


def _interval_builder(message_id: int, rate_hz: float) -> Callable[[Key, int], Any]:
    def build(key: Key, confirmation: int) -> Any:
        return msgs.set_message_interval(key[1], message_id, rate_hz, confirmation=confirmation)

    return build


def _min_pair_distance(pos: np.ndarray, fresh: np.ndarray) -> float | None:
    best = math.inf
    for k in range(pos.shape[0]):
        p = pos[k][fresh[k]]
        if len(p) < 2:
            continue
        d, _ = cKDTree(p).query(p, k=2)
        best = min(best, float(d[:, 1].min()))
    return None if not math.isfinite(best) else best


def _count_collisions(pos: np.ndarray, fresh: np.ndarray, rho_min: float) -> int:
    pairs: set[tuple[int, int]] = set()
    for k in range(pos.shape[0]):
        idx = np.flatnonzero(fresh[k])
        if len(idx) < 2:
            continue
        for a, b in cKDTree(pos[k][idx]).query_pairs(rho_min):
            pairs.add((int(idx[a]), int(idx[b])))
    return len(pairs)


def fly(
    show: Any, fleet: Fleet, config: FlyConfig, abort: AbortSignal | None = None
) -> dict[str, Any]:
    """Fly ``show`` over ``fleet`` (see the module docstring); returns the report dict."""
    return Flight(show, fleet, config, abort).run()
