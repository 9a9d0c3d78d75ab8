"""Vehicle parameters over a fleet: PARAM_REQUEST_READ, PARAM_SET, PARAM_VALUE, robust to loss.

The MAVLink parameter protocol has no acknowledgement of its own: a vehicle answers a
PARAM_REQUEST_READ with a PARAM_VALUE, and a PARAM_SET with the PARAM_VALUE of the parameter as
it now holds it (the *echo*: the acknowledgement of the set, and already a read of the stored
value). A request or its answer lost on the link is only seen as silence, so the ground station
re-sends. This module does what the ground stations do, per parameter:

* **one timeout and one retry count per parameter**, not one for the batch: MAVSDK's parameter
  client re-sends a get or set after its timeout (0.5 s by default), three times; QGroundControl's
  ParameterManager re-sends each unanswered read or write, up to 5 times. Under 20 % loss each way
  a round trip fails with probability 1 - 0.8^2 = 0.36, so 5 tries still leave 0.6 % of the
  parameters unanswered: with a dozen vehicles and some 25 parameters each a batch would fail in
  most runs. Here a set gets up to :data:`MAX_ATTEMPTS` (20: 0.36^20 = 1.3e-9 each) within a
  bounded total time (``timeout_s``, :data:`PARAM_TOTAL_S`). A read of a name the vehicle does
  not have is never answered (both autopilots ignore it), so a read gives up once its silence
  would be that unlikely for a parameter that exists, at the loss measured so far
  (:meth:`FleetParams.read_attempts`: 4 requests on a clean link, 14 at 20 % each way), counting
  only requests the vehicle is known to have had the chance to answer: a request sent after it,
  or a re-read of a parameter it did answer (a *probe*, sent with each re-sent read), was
  answered. A stalled vehicle or a round trip longer than the timeout vouches for nothing, so
  only a link that works can make a read give up early;
* **the timeout from the measured round trip**: per vehicle, the smoothed round trip and its
  variation as TCP keeps them (RFC 6298: ``srtt + 4 rttvar``), between :data:`RTO_MIN_S` and
  :data:`RTO_MAX_S`, :data:`RTO_INITIAL_S` before the first answer; only requests sent once are
  measured (Karn's rule: the answer to a re-sent request may be the answer to either); each
  re-send of the same parameter waits :data:`BACKOFF` times longer for every earlier request of it
  that nothing vouches for (above; up to :data:`RTO_MAX_S`), so a round trip that grew beyond the
  estimate is still caught, while on a link that answers a silence is taken for loss;
* **a window per vehicle** (:data:`WINDOW` requests outstanding), as a radio's buffers want, not a
  burst of every parameter at once;
* **a report of what failed**: after the retries, :attr:`FleetParams.failures` names per vehicle
  each parameter that did not answer, or whose echo did not carry the value set, with the tries
  and the time spent.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.link.fleet import Fleet, Key

PARAM_TOTAL_S = 15.0
"""Seconds one batch of reads or sets may take at most (every vehicle, every parameter)."""
MAX_ATTEMPTS = 20
"""Requests sent per parameter at most (the first and 19 re-sends)."""
RTO_INITIAL_S = 0.5
"""The re-send timeout before a vehicle's round trip is measured, s (MAVSDK's default)."""
RTO_MIN_S = 0.1
"""The re-send timeout is never shorter than this, s (loopback answers come within a tick)."""
RTO_MAX_S = 2.0
"""... nor longer than this, s."""
BACKOFF = 1.25
"""Each re-send of the same parameter waits this many times longer than the one before."""
WINDOW = 8
"""Requests outstanding per vehicle at most."""
MIN_READ_ATTEMPTS = 4
"""A read of a name no vehicle answers gives up after this many requests at least ..."""
UNKNOWN_P = 1e-6
"""... and otherwise once silence after that many requests has at most this probability if the
parameter existed (both autopilots ignore a name they do not know)."""

PARAM_TIMEOUT_S = PARAM_TOTAL_S
"""The old name of :data:`PARAM_TOTAL_S`."""


@dataclass
class ParamValue:
    """A parameter as a vehicle reported it (decoded value, MAV_PARAM_TYPE, fleet clock s)."""

    value: float
    param_type: int
    t_s: float


def _bytewise(fleet: Fleet, key: Key) -> bool:
    """PX4 carries integer parameters bytewise in the float field; ArduPilot casts."""
    return fleet.vehicles[key].autopilot.name == "px4"


def encode_param(value: float, param_type: int, bytewise: bool) -> float:
    """The PARAM_SET float field for ``value`` of ``param_type``."""
    if param_type != mav.MAV_PARAM_TYPE_REAL32 and bytewise:
        return float(struct.unpack("<f", struct.pack("<i", int(round(value))))[0])
    return float(value)


def decode_param(wire: float, param_type: int, bytewise: bool) -> float:
    """The value of a PARAM_VALUE float field of ``param_type``."""
    if param_type != mav.MAV_PARAM_TYPE_REAL32 and bytewise:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    if param_type != mav.MAV_PARAM_TYPE_REAL32:
        return float(round(wire))
    return float(wire)


def same_value(a: float, b: float) -> bool:
    """A PARAM_VALUE carries ``b`` as set (float32 on the wire)."""
    return math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6)


@dataclass
class RoundTrip:
    """One vehicle's round-trip estimate (RFC 6298), s."""

    srtt_s: float | None = None
    rttvar_s: float = 0.0

    def sample(self, r_s: float) -> None:
        """Fold in a measured round trip of a request sent once."""
        if self.srtt_s is None:
            self.srtt_s, self.rttvar_s = r_s, r_s / 2.0
        else:
            self.rttvar_s = 0.75 * self.rttvar_s + 0.25 * abs(self.srtt_s - r_s)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * r_s

    @property
    def rto_s(self) -> float:
        """The re-send timeout: ``srtt + 4 rttvar`` within [RTO_MIN_S, RTO_MAX_S]."""
        if self.srtt_s is None:
            return RTO_INITIAL_S
        return min(RTO_MAX_S, max(RTO_MIN_S, self.srtt_s + 4.0 * self.rttvar_s))


@dataclass
class _Pending:
    """One parameter of a batch in flight."""

    key: Key
    name: str
    value: float | None  # PARAM_SET: the value; PARAM_REQUEST_READ: None
    attempts: int = 0
    first_s: float = math.inf  # the first request of this batch (answers before it do not count)
    sent_s: float = -math.inf  # the last request
    wait_s: float = 0.0  # its timeout
    seen: list[float] = field(default_factory=list)  # values echoed that were not the one set
    sends: list[float] = field(default_factory=list)  # when each request went out (fleet clock)


class FleetParams:
    """PARAM_REQUEST_READ / PARAM_SET / PARAM_VALUE over a :class:`~showctl.link.fleet.Fleet`.

    The fleet keeps no parameters itself: this listens to its ``on_param`` hook while installed
    (``with FleetParams(fleet) as p:``); a fleet without MAVLink networks (MAVSDK) has no
    parameters here (:attr:`available` False). :attr:`values` holds the last PARAM_VALUE of each
    parameter per vehicle, :attr:`rtt_s` the measured round trips (s, requests sent once),
    :attr:`failures` what did not succeed after the retries (per vehicle: ``{name: why}``) and
    :attr:`last_batch_s` how long the last read or set took (s, fleet clock).
    """

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet
        self.values: dict[Key, dict[str, ParamValue]] = {}
        self.rtt_s: dict[Key, list[float]] = {}
        self.round_trip: dict[Key, RoundTrip] = {}
        self.failures: dict[Key, dict[str, str]] = {}
        self.last_batch_s = 0.0
        self._tries_answered = 0  # requests of parameters answered so far (all batches)
        self._answers = 0
        self._inflight: dict[tuple[Key, str], _Pending] = {}
        self._witness_s: dict[Key, float] = {}  # latest send of a request the vehicle answered
        self._probes: dict[Key, dict[str, float]] = {}  # known names re-read, when
        self._installed = False
        self.available = bool(getattr(fleet, "networks", None))

    def __enter__(self) -> FleetParams:
        if self.available:
            fleet = self.fleet
            for net in fleet.networks:
                if net.decode_ids is not None:
                    net.decode_ids = set(net.decode_ids) | {mav.MAVLINK_MSG_ID_PARAM_VALUE}
            fleet.on_param = self._on_param
            self._installed = True
        return self

    def __exit__(self, *exc: object) -> None:
        if self._installed:
            self.fleet.on_param = None
            self._installed = False

    # --- receiving ------------------------------------------------------------------------
    def _on_param(self, net: Any, sysid: int, msg: Any, now: float) -> None:
        key = (net.index, sysid)
        if key not in self.fleet.vehicles:
            return
        pid = msg.param_id
        name = (pid.decode(errors="replace") if isinstance(pid, bytes) else str(pid)).rstrip("\x00")
        bytewise = _bytewise(self.fleet, key)
        value = decode_param(float(msg.param_value), int(msg.param_type), bytewise)
        self.values.setdefault(key, {})[name] = ParamValue(value, int(msg.param_type), now)
        sent = self._probes.get(key, {}).pop(name, None)
        if sent is not None:  # a probe's answer (each probe outstanding has its own name)
            self._witness(key, sent)
        p = self._inflight.get((key, name))
        if p is None or p.attempts != 1 or now < p.sent_s:
            return  # Karn: a re-sent request's answer is of either request
        if p.value is not None and not same_value(value, p.value):
            return  # not the echo of this set (an older answer): no round trip to measure
        self.rtt_s.setdefault(key, []).append(now - p.sent_s)
        self.round_trip.setdefault(key, RoundTrip()).sample(now - p.sent_s)

    def _witness(self, key: Key, sent_s: float) -> None:
        """The vehicle answered a request sent at ``sent_s``: every request to it before then
        had its chance (the autopilots answer in order)."""
        self._witness_s[key] = max(self._witness_s.get(key, -math.inf), sent_s)

    def _witnessed(self, p: _Pending) -> int:
        """How many of ``p``'s requests a later answered request vouches for."""
        w = self._witness_s.get(p.key, -math.inf)
        return sum(1 for t in p.sends if t <= w)

    def _probe(self, key: Key, busy: set[str], now: float) -> None:
        """Re-read a parameter ``key`` already answered (not one of ``busy``, nor one probed
        already): its answer tells that the requests sent before it reached the vehicle and
        were answered or ignored. A probe whose answer was lost is dropped after RTO_MAX_S."""
        out = self._probes.setdefault(key, {})
        for n in [n for n, t in out.items() if now - t > RTO_MAX_S]:
            del out[n]
        known = [n for n in self.values.get(key, {}) if n not in busy and n not in out]
        if not known:
            return
        out[known[0]] = now
        self.fleet.send(key, mav.MAVLink_param_request_read_message(key[1], 1,
                                                                    known[0].encode(), -1))

    def _answered(self, p: _Pending) -> bool:
        got = self.values.get(p.key, {}).get(p.name)
        if got is None or got.t_s < p.first_s:
            return False
        if p.value is None:
            return True
        if same_value(got.value, p.value):
            return True
        if not p.seen or p.seen[-1] != got.value:
            p.seen.append(got.value)
        return False

    # --- sending --------------------------------------------------------------------------
    def _send(self, p: _Pending) -> bool:
        key = p.key
        if p.value is None:
            msg: Any = mav.MAVLink_param_request_read_message(key[1], 1, p.name.encode(), -1)
        else:
            known = self.values.get(key, {}).get(p.name)
            if known is None:
                return False
            wire = encode_param(p.value, known.param_type, _bytewise(self.fleet, key))
            msg = mav.MAVLink_param_set_message(key[1], 1, p.name.encode(), wire,
                                                known.param_type)
        self.fleet.send(key, msg)
        return True

    def _run(self, batch: list[_Pending], timeout_s: float) -> None:
        """Send every request of ``batch`` (a window per vehicle), re-send each on its own
        timeout, until all are answered, each has had :data:`MAX_ATTEMPTS`, or ``timeout_s``."""
        fleet = self.fleet
        start = fleet.clock()
        deadline = start + timeout_s
        queue: dict[Key, list[_Pending]] = {}
        for p in batch:
            queue.setdefault(p.key, []).append(p)
            self.failures.setdefault(p.key, {}).pop(p.name, None)
        open_: dict[Key, list[_Pending]] = {k: [] for k in queue}
        failed: list[tuple[_Pending, str]] = []
        try:
            while any(queue.values()) or any(open_.values()):
                now = fleet.clock()
                if now >= deadline:
                    break
                for key, waiting in queue.items():
                    rto = self.round_trip.get(key, RoundTrip()).rto_s
                    live = open_[key]
                    probe = False
                    for p in list(live):
                        if now - p.sent_s < p.wait_s:
                            continue
                        if p.attempts >= MAX_ATTEMPTS or (
                                p.value is None and self._witnessed(p) >= self.read_attempts()):
                            live.remove(p)
                            failed.append((p, "tries"))
                            continue
                        # back off for each request nothing vouches for (the round trip may
                        # have grown); while the vehicle answers, a silence is loss: re-send
                        # on the round trip's timeout
                        unvouched = len(p.sends) - self._witnessed(p)
                        p.attempts += 1
                        p.sent_s = now
                        p.sends.append(now)
                        p.wait_s = min(RTO_MAX_S, rto * BACKOFF ** unvouched)
                        self._send(p)
                        probe = probe or p.value is None
                    if probe:  # a read re-sent: vouch for it with a parameter known to answer
                        self._probe(key, {p.name for p in live}, now)
                    while waiting and len(live) < WINDOW:
                        p = waiting.pop(0)
                        self._inflight[(key, p.name)] = p
                        p.first_s = p.sent_s = now
                        p.sends = [now]
                        p.attempts = 1
                        p.wait_s = rto
                        if not self._send(p):
                            failed.append((p, "type"))
                            continue
                        live.append(p)
                fleet.poll(0.01)
                for live in open_.values():
                    for p in [p for p in live if self._answered(p)]:
                        live.remove(p)
                        self._inflight.pop((p.key, p.name), None)
                        self._tries_answered += p.attempts
                        self._answers += 1
                        self._witness(p.key, p.first_s)
        finally:
            now = fleet.clock()
            self.last_batch_s = now - start
            for key, live in open_.items():
                failed += [(p, "time") for p in live + queue[key]]
            for p, why in failed:
                self._inflight.pop((p.key, p.name), None)
                self.failures.setdefault(p.key, {})[p.name] = self._why(p, why, now)

    def read_attempts(self) -> int:
        """Requests (vouched for by a later answer) after which an unanswered read gives up: the
        fewest ``k`` with ``q^k <= UNKNOWN_P``, ``q`` the share of requests lost so far (of the
        parameters that were answered, with one lost and one answered request as a prior), within
        [MIN_READ_ATTEMPTS, MAX_ATTEMPTS]. A set does not give up early: its parameter answered
        a read, so it exists."""
        q = (self._tries_answered - self._answers + 1) / (self._tries_answered + 2)
        k = math.ceil(math.log(UNKNOWN_P) / math.log(q))
        return max(MIN_READ_ATTEMPTS, min(MAX_ATTEMPTS, k))

    def _why(self, p: _Pending, why: str, now: float) -> str:
        verb = "PARAM_REQUEST_READ" if p.value is None else "PARAM_SET"
        if why == "type":
            return "not set: its type is unknown (it never answered a read)"
        if p.attempts == 0:
            return f"{verb} never sent within the batch's {self.last_batch_s:.1f} s"
        spent = now - p.first_s
        if p.seen:
            return (f"{verb} of {p.value:g} echoed {p.seen[-1]:g} instead, "
                    f"{p.attempts} tries in {spent:.1f} s")
        return f"no PARAM_VALUE after {p.attempts} {verb} in {spent:.1f} s"

    # --- the operations -------------------------------------------------------------------
    def read(self, wanted: Mapping[Key, Iterable[str]], timeout_s: float = PARAM_TOTAL_S) -> None:
        """Ask every vehicle for its names and wait (at most ``timeout_s`` in all) for the
        answers; names a vehicle does not know stay unanswered (both autopilots ignore them) and
        are named in :attr:`failures`."""
        self._run([_Pending(k, n, None) for k, names in wanted.items() for n in names],
                  timeout_s)

    def set(
        self, wanted: Mapping[Key, Mapping[str, float]], timeout_s: float = PARAM_TOTAL_S
    ) -> None:
        """PARAM_SET each value (its type from an earlier :meth:`read`) until the echoed
        PARAM_VALUE carries it (the acknowledgement); then :meth:`read` them again (the
        read-back: :meth:`get` then gives what the vehicle holds, None where it did not answer;
        a parameter whose type is unknown is neither set nor read).
        Each half has at most ``timeout_s``; :attr:`failures` keeps the set's reason for a
        parameter whose set failed."""
        self._run([_Pending(k, n, float(v)) for k, kv in wanted.items() for n, v in kv.items()],
                  timeout_s)
        set_failed = {k: dict(v) for k, v in self.failures.items() if v}
        back: dict[Key, list[str]] = {}
        for key in wanted:
            for name in wanted[key]:
                if name not in self.values.get(key, {}):
                    continue  # never sent (its type unknown): nothing to read back
                self.values[key].pop(name)
                back.setdefault(key, []).append(name)
        self.read(back, timeout_s)
        for key, names in set_failed.items():
            for name, why in names.items():
                if name in wanted.get(key, {}):
                    self.failures.setdefault(key, {})[name] = why

    def get(self, key: Key, name: str) -> float | None:
        """The last value read of ``name`` on ``key`` (None: never answered)."""
        got = self.values.get(key, {}).get(name)
        return None if got is None else got.value

    def failed(self, key: Key) -> dict[str, str]:
        """``{parameter: why}`` of what failed on ``key`` after the retries (empty: nothing)."""
        return dict(self.failures.get(key, {}))
