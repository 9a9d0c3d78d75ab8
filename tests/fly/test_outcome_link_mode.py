"""Outcomes tell the truth about links that failed and vehicles that left the show's mode.

The pure judge and the downtime counter first; then one flight (ArduPilot over TCP, the emulator's
transport, each of two vehicles behind a relay the test controls), shared by every end-to-end
assertion:

* sysid 1's TCP connection is closed 2 s into the show; fly reconnects at once (the relay keeps
  listening). The vehicle is never lost, yet the flight is ``degraded``: ``link_failed`` names
  sysid 1 with the count and the time without link. (Its own GCS failsafe may then land it too,
  reported as ``mode_lost`` to LAND after a long stall: FS_GCS_TIMEOUT is three of fly's
  HEARTBEAT periods, and fly sends one at the first poll after a reconnect.)
* sysid 2 is switched to LOITER 3 s into the show by a second ground station (sysid 250) talking
  through the same link, as an operator on a router would (or an RC switch), then to LAND 5.5 s
  in. fly never fights it (the truth shows no GUIDED again), the others avoid it, and the flight
  is ``degraded`` with ``mode_lost`` naming sysid 2, LOITER and the show time.
"""

from __future__ import annotations

import math
import queue
import selectors
import socket
import threading
from typing import Any

import numpy as np
import pytest
from flyharness import DATA, min_true_distance
from pymavlink.dialects.v20 import ardupilotmega as mav

from showctl.control.safety import SafetyThresholds
from showctl.errors import SafetyError
from showctl.flight import events as ev
from showctl.flight.outcome import FleetFacts, LinkDowntime, Outcome, VehicleFacts, judge
from showctl.flight.sequence import AbortSignal, Flight, FlyConfig
from showctl.link.fleet import open_fleet
from showctl.link.sitl_adapter import emulator_config
from showctl.show import load_show

TH = SafetyThresholds(rho_min_m=1.0, min_distance_m=3.0)
SHOW = DATA / "triangle_short.yaml"
LOITER, LAND = 5, 9
"""ArduCopter mode numbers."""


def _ok(drone: int, **kw: Any) -> VehicleFacts:
    base: dict[str, Any] = dict(
        drone=drone, network=0, sysid=drone, finished=True, lost=False, disarmed=True,
        max_position_age_s=0.1, closest_m=5.0, closest_to=1 if drone != 1 else 2,
    )
    base.update(kw)
    return VehicleFacts(**base)


# --- the judge ---------------------------------------------------------------------------------
def test_a_link_failure_degrades_naming_the_sysid_count_and_time():
    v = judge([_ok(1), _ok(2, sysid=7, link_failures=2, link_down_s=0.61)], FleetFacts(), TH)
    assert v.outcome is Outcome.DEGRADED and v.exit_code == 1
    (r,) = v.reasons
    assert (r.kind, r.sysid, r.drone) == ("link_failed", 7, 2)
    assert "sysid 7" in r.detail and "2 times" in r.detail and "0.61 s" in r.detail
    row = v.vehicles[1]
    assert row.outcome == "degraded" and row.reasons == ("link_failed",)
    assert (row.link_failures, row.link_down_s) == (2, 0.61)
    # the time without link is unknown (e.g. MAVSDK): the count alone
    v = judge([_ok(1, link_failures=1)], FleetFacts(), TH)
    assert v.reasons[0].detail.endswith("link failed once")


def test_a_lost_vehicle_is_not_counted_again_for_its_link():
    v = judge(
        [_ok(1), _ok(2, lost=True, finished=False, disarmed=False, link_failures=1,
                    link_down_s=30.0)],
        FleetFacts(),
        TH,
    )
    assert [r.kind for r in v.reasons] == ["lost", "failed_to_land"]


def test_leaving_the_mode_degrades_naming_mode_and_time_not_also_not_finished():
    v = judge(
        [_ok(1), _ok(2, sysid=5, finished=False, mode_lost_to="POSCTL", mode_lost_t_s=4.25)],
        FleetFacts(),
        TH,
    )
    assert v.outcome is Outcome.DEGRADED and v.exit_code == 1
    (r,) = v.reasons  # not also "did not fly the show": mode_lost says why
    assert (r.kind, r.sysid) == ("mode_lost", 5)
    assert "POSCTL" in r.detail and "4.2 s" in r.detail and "sysid 5" in r.detail
    assert v.vehicles[1].mode_lost_to == "POSCTL" and v.vehicles[1].mode_lost_t_s == 4.25
    # still in the air at the end: that is a second fact, reported too
    v = judge([_ok(1, finished=False, disarmed=False, mode_lost_to="LOITER", mode_lost_t_s=1.0)],
              FleetFacts(), TH)
    assert [r.kind for r in v.reasons] == ["mode_lost", "failed_to_land"]
    # lost covers a silent vehicle whatever its last mode said
    v = judge([_ok(1, lost=True, finished=False, mode_lost_to="RTL", mode_lost_t_s=1.0)],
              FleetFacts(), TH)
    assert [r.kind for r in v.reasons] == ["lost"]


def test_no_link_failure_and_no_mode_change_is_completed():
    v = judge([_ok(1, link_failures=0), _ok(2)], FleetFacts(), TH)
    assert v.outcome is Outcome.COMPLETED and v.vehicles[0].link_failures == 0


def test_link_downtime_counts_gaps_since_the_start_only():
    d = LinkDowntime(3)
    d.start([1, 0, 0])  # drone 1 failed once before arming: not the flight's
    d.update(10.0, [True, False, True])
    d.update(10.4, [True, True, True])
    d.update(12.0, [True, False, True])
    np.testing.assert_allclose(d.total_s(12.5), [0.0, 0.9, 0.0])
    np.testing.assert_array_equal(d.failures([1, 2, 0]), [0, 2, 0])
    d.update(13.0, [True, True, True])
    np.testing.assert_allclose(d.total_s(20.0), [0.0, 1.4, 0.0])


# --- one flight for every end-to-end assertion -----------------------------------------------
class Relay:
    """A TCP relay between fly and one emulated vehicle, as a MAVLink router on its link.

    :meth:`drop` closes the relayed connection (fly sees it close and reconnects: the relay keeps
    listening and opens a new upstream connection, which the emulator takes as its client);
    :meth:`inject` sends a frame from a second ground station up to the vehicle.
    """

    def __init__(self, target: int) -> None:
        self.target = target
        self.srv = socket.socket()
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", 0))
        self.srv.listen(4)
        self.port = int(self.srv.getsockname()[1])
        self.accepted = 0
        self._jobs: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self._stop = threading.Event()
        self._th = threading.Thread(target=self._run, daemon=True)
        self._th.start()

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self.srv, selectors.EVENT_READ, None)
        pair: tuple[socket.socket, socket.socket] | None = None

        def close_pair() -> None:
            nonlocal pair
            if pair is not None:
                for s in pair:
                    sel.unregister(s)
                    s.close()
                pair = None

        while not self._stop.is_set():
            while not self._jobs.empty():
                what, data = self._jobs.get()
                if what == "drop":
                    close_pair()
                elif pair is not None:
                    pair[1].sendall(data)
            for key, _ in sel.select(0.02):
                if key.data is None:
                    client, _ = self.srv.accept()
                    close_pair()
                    up = socket.create_connection(("127.0.0.1", self.target), timeout=2.0)
                    client.setblocking(False)
                    up.setblocking(False)
                    pair = (client, up)
                    sel.register(client, selectors.EVENT_READ, up)
                    sel.register(up, selectors.EVENT_READ, client)
                    self.accepted += 1
                    continue
                src = key.fileobj
                assert isinstance(src, socket.socket)
                try:
                    data = src.recv(65536)
                    if data:
                        key.data.sendall(data)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    data = b""
                if not data:
                    close_pair()
                    break
        close_pair()
        sel.close()
        self.srv.close()

    def drop(self) -> None:
        self._jobs.put(("drop", b""))

    def inject(self, frame: bytes) -> None:
        self._jobs.put(("send", frame))

    def close(self) -> None:
        self._stop.set()
        self._th.join(5)


def _set_mode(sysid: int, mode: int) -> bytes:
    """DO_SET_MODE from a second ground station (sysid 250, MAV_COMP_ID_MISSIONPLANNER)."""
    gcs = mav.MAVLink(None, srcSystem=250, srcComponent=190)
    msg = gcs.command_long_encode(
        sysid, 1, mav.MAV_CMD_DO_SET_MODE, 0, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode,
        0, 0, 0, 0, 0,
    )
    return bytes(msg.pack(gcs))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from sitl import Emulator, free_tcp_ports

    show = load_show(SHOW)
    cfg = emulator_config(
        show, flavor="ardupilot", tcp_base_port=free_tcp_ports(show.n)[0], speedup=2.0
    )
    log_dir = tmp_path_factory.mktemp("outcome_link_mode")
    times: dict[str, float] = {}
    emulator = Emulator(cfg)
    with emulator:
        relays = [Relay(emulator.tcp_ports[0]), Relay(emulator.tcp_ports[1])]
        ports = [relays[0].port, relays[1].port, emulator.tcp_ports[2]]
        fleet = open_fleet(
            tcp=[",".join(f"127.0.0.1:{p}" for p in ports)], log_dir=log_dir,
            clock=emulator.sim_time,
        )
        flight = Flight(
            show, fleet, FlyConfig(yes=True, log_dir=log_dir, land_timeout_s=40.0), AbortSignal()
        )

        def show_t() -> float:
            clock = flight.show_clock
            return -math.inf if clock is None else fleet.clock() - clock.start_s

        def faults() -> None:
            for at, name, act in (
                (2.0, "drop", lambda: relays[0].drop()),
                (3.0, "loiter", lambda: relays[1].inject(_set_mode(2, LOITER))),
                (5.5, "land", lambda: relays[1].inject(_set_mode(2, LAND))),
            ):
                if not emulator.wait_until(lambda at=at: show_t() > at, 120):
                    return
                times[name] = emulator.sim_time()
                act()

        th = threading.Thread(target=faults, daemon=True)
        th.start()
        error = None
        try:
            flight.run()
        except Exception as exc:  # noqa: BLE001 - inspected below
            error = exc
        finally:
            fleet.close()
            th.join(10)
            for r in relays:
                r.close()
        final = emulator.snapshot()
        truth = emulator.truth()
    assert flight.report is not None
    return {
        "error": error,
        "report": flight.report.as_dict(),
        "events": list(flight.events),
        "final": final,
        "truth": truth,
        "times": times,
        "accepted": [r.accepted for r in relays],
    }


def _text(run: dict[str, Any]) -> str:
    return f"{run['error']!r}\n" + "\n".join(e.text() for e in run["events"])


STALL_MS = 900.0
"""A loop period (fleet clock) this long stopped the setpoint stream past the vehicles' own
setpoint-loss timeout (``safety.link_loss.timeout_s``, 1 s): on a loaded machine a vehicle may
then truly fail safe, and the outcome must say so."""


def _extras(rep: dict[str, Any], expected: set[tuple[str, int]]) -> list[dict[str, Any]]:
    """Reasons beyond ``expected``, each asserted to be a vehicle's own failsafe reported
    truthfully: ``mode_lost`` to a landing mode after fly's loop stalled (or, for sysid 1 over
    the relay, after its link dropped: ArduCopter's FS_GCS_TIMEOUT is 3 s, twelve of fly's 4 Hz
    HEARTBEATs, one re-sent at the first poll after a reconnect), or ``stale`` in such a stall."""
    extra = [r for r in rep["reasons"] if (r["kind"], r["sysid"]) not in expected]
    for r in extra:
        stalled = rep["loop_period_max_ms"] >= STALL_MS
        if r["kind"] == "mode_lost":
            assert any(m in r["detail"] for m in ("LAND", "RTL")), r
            assert stalled or r["sysid"] == 1, (r, rep["loop_period_max_ms"])
        else:
            assert r["kind"] == "stale" and stalled, (r, rep["loop_period_max_ms"])
    return extra


@pytest.mark.timeout(200)
def test_flight_is_degraded_exit_1_and_names_only_the_two(run):
    assert isinstance(run["error"], SafetyError) and run["error"].exit_code == 1, _text(run)
    rep = run["report"]
    assert rep["outcome"] == "degraded", rep["reasons"]
    kinds = {(r["kind"], r["sysid"]) for r in rep["reasons"]}
    assert kinds >= {("link_failed", 1), ("mode_lost", 2)}, rep["reasons"]
    extra = _extras(rep, {("link_failed", 1), ("mode_lost", 2)})
    rows = {r["sysid"]: r for r in rep["vehicle_outcomes"]}
    if not any(r["sysid"] == 3 for r in extra):
        assert rows[3]["outcome"] == "completed" and rows[3]["reasons"] == []
    assert "sysid 1" in str(run["error"]) and "sysid 2" in str(run["error"])


@pytest.mark.timeout(200)
def test_reconnected_link_is_link_failed_with_count_and_time(run):
    rep = run["report"]
    assert set(run["times"]) == {"drop", "loiter", "land"}, _text(run)
    assert run["accepted"][0] == 2  # fly reconnected through the relay
    assert not [e for e in run["events"] if isinstance(e, ev.VehicleLost)], _text(run)
    row = {r["sysid"]: r for r in rep["vehicle_outcomes"]}[1]
    assert row["outcome"] == "degraded" and row["reasons"][0] == "link_failed"
    assert set(row["reasons"][1:]) <= {"mode_lost", "stale"}, row  # see _extras
    assert row["link_failures"] == 1
    # backoff 0.2 s (wall) at speedup 2: a fraction of a second of sim time without link
    assert 0.0 < row["link_down_s"] < 3.0, row
    (r,) = [r for r in rep["reasons"] if r["sysid"] == 1 and r["kind"] == "link_failed"]
    assert "link failed once" in r["detail"] and f"{row['link_down_s']:.2f} s" in r["detail"]
    assert rep["links"][0]["link_failures"] == 1


@pytest.mark.timeout(200)
def test_mode_change_is_mode_lost_never_fought(run):
    rep = run["report"]
    lost = [e for e in run["events"] if isinstance(e, ev.ModeLost) and e.drone == 2]
    assert [(e.drone, e.vehicle, e.mode) for e in lost] == [(2, "sysid 2", "LOITER")], _text(run)
    assert 3.0 <= lost[0].t_s <= 5.0, lost
    row = {r["sysid"]: r for r in rep["vehicle_outcomes"]}[2]
    assert row["reasons"] == ["mode_lost"] and row["mode_lost_to"] == "LOITER"
    assert row["mode_lost_t_s"] == pytest.approx(lost[0].t_s)
    assert rep["vehicles"][1]["phase"] == "mode_lost"
    (r,) = [r for r in rep["reasons"] if r["sysid"] == 2]
    assert "LOITER" in r["detail"] and f"show time {lost[0].t_s:.1f} s" in r["detail"]
    # the truth: after the operator's switch the vehicle flew LOITER then LAND, never GUIDED
    # again (fly did not take it back), and landed and disarmed by itself
    t = np.asarray(run["truth"]["t_s"])
    modes = np.asarray(run["truth"]["mode"])[:, 1]
    after = modes[t > run["times"]["loiter"] + 0.5]
    assert len(after) and "GUIDED" not in set(after.tolist()), set(after.tolist())
    assert {"LOITER", "LAND"} <= set(after.tolist())


@pytest.mark.timeout(200)
def test_everyone_landed_and_kept_clear(run):
    final = run["final"]
    assert not np.any(final["armed"]) and np.all(final["landed"]), final
    assert min_true_distance(run["truth"]) >= 1.0
    expected = {("link_failed", 1), ("mode_lost", 2)}
    left = {r["sysid"] for r in _extras(run["report"], expected) if r["kind"] == "mode_lost"}
    finished = [d for d in (1, 3) if d not in left]  # the metrics need two drones
    assert run["report"].get("metrics_drones") == (finished if len(finished) >= 2 else None)


# --- PX4: the vehicle's own failsafe takes it out of OFFBOARD --------------------------------
@pytest.fixture(scope="module")
def px4_run() -> Any:
    from flyharness import fly_sitl

    def battery_3s_into_show(emu: Any, flight: Flight) -> None:
        def show_t() -> float:
            clock = flight.show_clock
            return -math.inf if clock is None else flight.fleet.clock() - clock.start_s

        if emu.wait_until(lambda: show_t() > 3.0, 90):
            emu.fail_battery(2)  # sysid 3: battery critical, PX4 lands by itself

    return fly_sitl(SHOW, flavor="px4", speedup=3.0, during=battery_3s_into_show)


@pytest.mark.timeout(200)
def test_px4_battery_failsafe_is_mode_lost_to_auto_land(px4_run):
    run = px4_run
    assert isinstance(run.error, SafetyError), run.error
    rep = run.report
    assert rep["outcome"] == "degraded", rep["reasons"]
    assert ("mode_lost", 3) in {(r["kind"], r["sysid"]) for r in rep["reasons"]}, rep["reasons"]
    extra = _extras(rep, {("mode_lost", 3)})
    assert all(r["sysid"] != 3 for r in extra), extra
    (e,) = [e for e in run.of(ev.ModeLost) if e.drone == 3]
    assert e.mode == "AUTO.LAND" and 3.0 <= e.t_s <= 4.5, e
    assert rep["vehicles"][2]["phase"] == "mode_lost"
    # fly never took it back into OFFBOARD: it landed where it was and disarmed by itself (PX4
    # then shows the user's intended mode, OFFBOARD, again, disarmed on the ground)
    mode = np.asarray(run.truth["mode"])[:, 2]
    armed = np.asarray(run.truth["armed"])[:, 2]
    i = int(np.flatnonzero(mode == "AUTO.LAND")[0])
    assert set(mode[i:][armed[i:]].tolist()) == {"AUTO.LAND"}
    assert not np.any(run.final["armed"]) and np.all(run.final["landed"]), run.final
    assert min_true_distance(run.truth) >= 1.0
    left = {r["drone"] for r in extra if r["kind"] == "mode_lost"}
    finished = [d for d in (1, 2) if d not in left]  # the metrics need two drones
    assert rep.get("metrics_drones") == (finished if len(finished) >= 2 else None)
