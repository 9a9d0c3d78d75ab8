"""Finding the show's vehicles and asking them for telemetry (I/O over a fleet; never arms).

Used by fly (:mod:`showctl.flight.sequence`) and by the live preflight checks
(``showctl preflight --udp/--tcp``, :func:`survey`).

Discovery cannot be denied by a foreign system: the show's expected vehicles
(:func:`showctl.flight.placement.is_expected`) come first; once they are all heard, every other
system is reported (``ForeignSystemIgnored``) and ignored. Only when too few expected vehicles
answer (after :data:`FILL_GRACE_S`) do unexpected ones become candidates, and then only those
that give a position (:func:`select_positioned`); none is ever waited on. A sysid heard from two
live addresses is refused with both named (``DuplicateSysid``). Without signing, a warning says
that anyone on the network can steer the show (``UnsignedLink``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.errors import AbortedError, LinkError
from showctl.events import emit
from showctl.flight import placement
from showctl.flight.events import (
    LOGGER,
    DuplicateSysid,
    ForeignSystemIgnored,
    TelemetryFallback,
    UnexpectedSystemUsed,
    UnsignedLink,
    WaitingForVehicles,
)
from showctl.link.fleet import Fleet, Key, open_fleet
from showctl.show.model import Show
from showctl.vehicle_status import VehicleStatus

SETTLE_S = 0.3
"""After the last expected vehicle is heard, wait this long for stragglers (s), so a spare
vehicle does not take a slot by timing."""

FILL_GRACE_S = 2.0
"""When every fixed-sysid vehicle and enough vehicles in all are heard, but not every expected one,
wait this much longer for the expected ones before unexpected ones fill in (s)."""

MAV_RESULT_IN_PROGRESS = mav.MAV_RESULT_IN_PROGRESS
MAV_CMD_SET_MESSAGE_INTERVAL = mav.MAV_CMD_SET_MESSAGE_INTERVAL


class DiscoveryError(LinkError):
    """Discovery failed; ``check`` says why: ``discovery`` (vehicles missing), ``signing`` or
    ``autopilot`` (one fly cannot fly)."""

    def __init__(self, message: str, check: str) -> None:
        super().__init__(message)
        self.check = check


@dataclass(frozen=True)
class CommandRetry:
    """How commands are retried: ``timeout_s`` per attempt, ``retries`` re-sends (s, count)."""

    timeout_s: float = 1.0
    retries: int = 3


def heard(fleet: Fleet) -> list[Key]:
    """Vehicles whose HEARTBEAT was received, sorted."""
    return sorted(k for k, v in fleet.vehicles.items() if math.isfinite(v.heartbeat_t_s))


def _check_signing(fleet: Fleet, *, final: bool = False) -> None:
    problems = fleet.signing_problems(final=final)
    if problems:
        raise DiscoveryError(problems[0].text() + "; nothing was armed", "signing")


def unsigned_networks(fleet: Fleet) -> list[str]:
    """Descriptions of the fleet's networks that run without a signing key (a fleet whose links
    are not showctl's own, e.g. MAVSDK's, never signs)."""
    nets = getattr(fleet, "networks", [])
    if not nets:
        return list(fleet.describe_networks())
    return [n.describe() for n in nets if getattr(n, "signing_key", None) is None]


def warn_unsigned(fleet: Fleet, *, log: bool = True) -> UnsignedLink | None:
    """The ``UnsignedLink`` warning when a network runs without signing (emitted on the flight
    logger with ``log``), or None."""
    names = unsigned_networks(fleet)
    if not names:
        return None
    event = UnsignedLink(tuple(names))
    if log:
        emit(LOGGER, event)
    return event


def _address(fleet: Fleet, key: Key) -> str:
    addr = getattr(fleet, "address_of", None)
    got = addr(key) if addr is not None else None
    return got or "an unknown address"


def _check_duplicates(fleet: Fleet, keys: set[Key]) -> None:
    finder = getattr(fleet, "duplicate_sysids", None)
    if finder is None:
        return
    for key, addresses in finder():
        if key in keys:
            name = fleet.vehicles[key].name() if key in fleet.vehicles else f"sysid {key[1]}"
            emit(LOGGER, DuplicateSysid(name, tuple(addresses)))
            raise DiscoveryError(
                f"{name} is heard from {' and '.join(addresses)}: two systems share that sysid "
                "(give each vehicle its own MAV_SYS_ID / MAV_SYSID); nothing was armed",
                "duplicate_sysid",
            )


def discover(
    fleet: Fleet, show: Show, *, timeout_s: float, abort_level: Callable[[], int]
) -> list[Key]:
    """Wait for the show's vehicles; return the candidates: the expected vehicles heard, then
    (only when too few expected ones answered) the unexpected ones (see the module docstring).

    Raises
    ------
    DiscoveryError
        On timeout (naming the missing sysids), a signing problem, a duplicated sysid, or an
        autopilot fly cannot fly.
    AbortedError
        When ``abort_level()`` becomes non-zero.
    """
    n = int(show.n)
    fixed, free = placement.expected_keys(show)
    wanted = sorted(fixed)
    n_free = n - len(wanted)
    emit(LOGGER, WaitingForVehicles(n, tuple(fleet.describe_networks())))
    deadline = fleet.clock() + timeout_s
    settle: float | None = None
    enough_since: float | None = None
    fill = False
    while True:
        fleet.poll(0.05)
        _check_signing(fleet)
        got = set(heard(fleet))
        expected = {k for k in got if k in fixed or (k not in fixed and k[1] in free)}
        exp_free = [k for k in expected if k not in fixed]
        missing = [k for k in wanted if k not in got]
        others = [k for k in got if k not in wanted]
        _check_duplicates(fleet, expected)
        now = fleet.clock()
        if not missing and len(exp_free) >= n_free:
            settle = settle if settle is not None else now + SETTLE_S
            if now >= settle:
                break
        elif not missing and len(others) >= n_free:
            enough_since = enough_since if enough_since is not None else now
            if now - enough_since >= FILL_GRACE_S:
                fill = True
                break
        if abort_level():
            raise AbortedError("aborted while discovering vehicles; nothing was armed")
        if now > deadline:
            _check_signing(fleet, final=True)
            parts = []
            if missing:
                names = ", ".join(
                    f"sysid {s}" + (f" (network {net})" if net else "") for net, s in missing
                )
                parts.append(f"no HEARTBEAT from {names}")
            if len(others) < n_free:
                listed = ", ".join(f"sysid {s}" for _, s in sorted(others))
                parts.append(
                    f"heard {len(others)} of the {n_free} vehicles without a fixed sysid"
                    + (f" ({listed})" if others else "")
                )
            raise DiscoveryError(
                f"discovery timed out after {timeout_s:g} s: "
                + "; ".join(parts)
                + "; nothing was armed",
                "discovery",
            )
    unexpected = sorted(got - expected)
    keys = sorted(expected)
    if fill:
        keys += unexpected
        for k in unexpected:
            emit(LOGGER, UnexpectedSystemUsed(fleet.vehicles[k].name(), _address(fleet, k)))
    else:
        for k in unexpected:
            emit(
                LOGGER,
                ForeignSystemIgnored(
                    fleet.vehicles[k].name(), _address(fleet, k), "not a vehicle of the show"
                ),
            )
    bad = [k for k in keys if not fleet.vehicles[k].autopilot.supported]
    if bad:
        names = ", ".join(f"sysid {k[1]} (autopilot {fleet.vehicles[k].autopilot_id})" for k in bad)
        raise DiscoveryError(
            f"unsupported autopilot on {names}: fly knows PX4 and ArduPilot "
            "(use --flavor to force one)",
            "autopilot",
        )
    return keys


def select_positioned(
    fleet: Fleet, show: Show, keys: Sequence[Key], *, need_local: bool = False
) -> tuple[list[Key], list[Key]]:
    """Which candidates to use and which are still awaited, by their positions.

    Every expected vehicle is awaited until it gives a position (global, and local with
    ``need_local``). Unexpected candidates (only present when too few expected vehicles answered)
    are used when they give one and never awaited beyond the number of drones still without a
    vehicle.

    Returns
    -------
    chosen, waiting
        The vehicles to assign (expected ones, then unexpected ones with a position), and those
        still awaited (empty: go on).
    """

    def has(k: Key) -> bool:
        return fleet.geodetic(k) is not None and (
            not need_local or fleet.vehicles[k].offset_show_m is not None
        )

    flags = placement.is_expected(show, keys)
    expected = [k for k, e in zip(keys, flags, strict=True) if e]
    unexpected = [k for k, e in zip(keys, flags, strict=True) if not e]
    waiting = [k for k in expected if not has(k)]
    need = int(show.n) - len(expected)
    if need <= 0:
        return expected, waiting
    ready = [k for k in unexpected if has(k)]
    if len(ready) < need:
        waiting += [k for k in unexpected if not has(k)]
    return expected + ready, waiting


def ignore_positionless(fleet: Fleet, keys: Sequence[Key], chosen: Sequence[Key]) -> None:
    """Report the candidates left out for giving no position (``ForeignSystemIgnored``)."""
    for k in keys:
        if k not in chosen:
            emit(
                LOGGER,
                ForeignSystemIgnored(
                    fleet.vehicles[k].name(), _address(fleet, k), "gives no position"
                ),
            )


def command_all(
    fleet: Fleet,
    keys: Sequence[Key],
    send: Callable[[Key, int], None],
    command_id: int,
    retry: CommandRetry,
    *,
    pump: Callable[[], None] | None = None,
) -> dict[Key, int | None]:
    """Send a command to every vehicle in ``keys`` and collect its COMMAND_ACKs, with retries.

    ``send(key, attempt)`` sends it (the attempt is the MAVLink confirmation number).
    Unacknowledged commands are re-sent after ``retry.timeout_s``, up to ``retry.retries``
    times; ``pump`` runs every poll (e.g. to keep a setpoint stream alive).

    Returns
    -------
    dict
        key -> MAV_RESULT, or None when no ack came.
    """
    result: dict[Key, int | None] = {k: None for k in keys}
    pending = list(keys)
    for attempt in range(retry.retries + 1):
        sent_at = fleet.clock()
        for k in pending:
            fleet.vehicles[k].acks.pop(command_id, None)
            send(k, attempt)
        deadline = sent_at + retry.timeout_s
        while pending and fleet.clock() < deadline:
            fleet.poll(0.01)
            if pump is not None:
                pump()
            still = []
            for k in pending:
                ack = fleet.vehicles[k].acks.get(command_id)
                if ack is not None and ack[1] >= sent_at and ack[0] != MAV_RESULT_IN_PROGRESS:
                    result[k] = ack[0]
                else:
                    still.append(k)
            pending = still
        if not pending:
            break
    return result


def request_telemetry(
    fleet: Fleet, keys: Sequence[Key], rate_hz: float, retry: CommandRetry
) -> None:
    """Ask each vehicle for what the loop needs at its rate; switch off what it does not use.

    Vehicles are grouped by autopilot (each autopilot object says what to ask for). A vehicle
    that refuses SET_MESSAGE_INTERVAL gets its autopilot's fallback request (ArduPilot:
    REQUEST_DATA_STREAM).
    """
    # SET_MESSAGE_INTERVAL is idempotent: retried more than other commands, since a stream
    # never asked for is a vehicle refused later (at 20 % loss each way an attempt goes
    # unanswered 36 % of the time: four attempts left one stream in 60 unasked, nine one in 10^4)
    retry = CommandRetry(retry.timeout_s, max(retry.retries, TELEMETRY_RETRIES))
    refused: set[Key] = set()
    groups: dict[str, list[Key]] = {}
    for k in keys:
        groups.setdefault(fleet.vehicles[k].autopilot.name, []).append(k)
    for group in groups.values():
        reqs = fleet.vehicles[group[0]].autopilot.telemetry(rate_hz)
        # first cut the unasked flood (fire and forget, twice: a lost one only costs CPU)
        for _ in range(2):
            for req in (r for r in reqs if r.rate_hz <= 0):
                for k in group:
                    fleet.set_message_interval(k, req.message_id, 0.0)
                fleet.poll(0.0)
            end = fleet.clock() + 0.2
            while fleet.clock() < end:
                fleet.poll(0.02)
        # then what the loop needs, each acknowledged (retried)
        for req in (r for r in reqs if r.rate_hz > 0):

            def send(
                k: Key, attempt: int, mid: int = req.message_id, hz: float = req.rate_hz
            ) -> None:
                fleet.set_message_interval(k, mid, hz, confirmation=attempt)

            res = command_all(fleet, group, send, MAV_CMD_SET_MESSAGE_INTERVAL, retry)
            refused |= {k for k, r in res.items() if r != mav.MAV_RESULT_ACCEPTED}
    for k in sorted(refused):
        if fleet.request_fallback_telemetry(k, rate_hz):
            emit(LOGGER, TelemetryFallback(fleet.vehicles[k].name()))
            for _ in range(FALLBACK_REPEATS - 1):  # unacknowledged: sent again, idempotent
                fleet.poll(0.05)
                fleet.request_fallback_telemetry(k, rate_hz)


TELEMETRY_RETRIES = 8
"""Re-sends of each SET_MESSAGE_INTERVAL at least (whatever the commands' retry count)."""
FALLBACK_REPEATS = 3
"""How often the unacknowledged fallback stream request (ArduPilot REQUEST_DATA_STREAM) is sent."""
SURVEY_RATE_HZ = 20.0
"""Position rate asked for while surveying, Hz (fly's default loop rate)."""


@dataclass(frozen=True)
class VehicleSurvey:
    """What listening to the vehicles found (the input of the live checks).

    Attributes
    ----------
    statuses
        One snapshot per vehicle heard, sorted by (network, sysid).
    vehicle_of_drone
        ``(N,)`` index into ``statuses`` of each show drone's vehicle (-1: none), as fly
        assigns (:func:`showctl.flight.placement.assign_statuses`).
    """

    statuses: list[VehicleStatus]
    vehicle_of_drone: npt.NDArray[np.int64]


def survey(
    show: Show,
    *,
    udp: Sequence[str] = (),
    tcp: Sequence[str] = (),
    flavor: str = "auto",
    signing_key: str | None = None,
    timeout_s: float = 10.0,
    listen_s: float = 3.0,
    warn: Callable[[str], None] | None = None,
    log_dir: Path | None = None,
) -> VehicleSurvey:
    """Listen to the vehicles of ``--udp``/``--tcp`` as fly would, never arming or commanding.

    Fly's discovery, telemetry requests, origin from the vehicles and assignment; a vehicle that
    is not heard becomes a ``vehicle_missing`` finding of the live checks instead of an error
    (``warn`` gets the discovery error's words).
    """
    fleet = open_fleet(udp=udp, tcp=tcp, signing_key=signing_key, flavor=flavor, log_dir=log_dir)
    try:
        unsigned = warn_unsigned(fleet, log=warn is None)
        if unsigned is not None and warn is not None:
            warn(f"warning: {unsigned.text()}")
        try:
            keys = discover(fleet, show, timeout_s=timeout_s, abort_level=lambda: 0)
        except LinkError as exc:
            if warn is not None:
                warn(f"warning: {exc}")
            keys = heard(fleet)
        if keys:
            request_telemetry(fleet, keys, SURVEY_RATE_HZ, CommandRetry())
        end = fleet.clock() + listen_s
        origin = show.origin
        while fleet.clock() < end:
            fleet.poll(0.05)
            if origin is not None:
                fleet.update_offsets(origin)
        geo = [fleet.geodetic(k) for k in keys]
        if origin is None and keys and all(g is not None for g in geo):
            origin = placement.origin_from_vehicles(show, keys, np.array(geo, dtype=np.float64))
            fleet.update_offsets(origin)
        statuses = [fleet.status(k, origin) for k in keys]
    finally:
        fleet.close()
    return VehicleSurvey(statuses, placement.assign_statuses(show, statuses))
