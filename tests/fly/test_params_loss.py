"""Parameters under loss (:mod:`showctl.link.params`): per-parameter retries on a timeout from the
measured round trip, the PARAM_VALUE echo as the acknowledgement of a PARAM_SET, a bounded total
time, and a per-vehicle report of what failed; against the real emulator over loopback UDP."""

from __future__ import annotations

import time

import numpy as np
import pytest

from showctl.flight.failsafe import LinkLossPolicy, apply_failsafe
from showctl.flight.gate import read_fleet_limits
from showctl.link.fleet import open_fleet
from showctl.link.params import (
    MAX_ATTEMPTS,
    RTO_INITIAL_S,
    RTO_MAX_S,
    RTO_MIN_S,
    FleetParams,
    RoundTrip,
)
from sitl import Emulator, EmulatorConfig, FaultConfig, free_udp_ports


def test_round_trip_estimate_is_rfc6298_within_its_bounds():
    rt = RoundTrip()
    assert rt.rto_s == RTO_INITIAL_S  # nothing measured yet
    rt.sample(0.2)
    assert (rt.srtt_s, rt.rttvar_s) == (0.2, 0.1)
    assert rt.rto_s == pytest.approx(0.6)  # srtt + 4 rttvar
    rt.sample(0.1)
    assert rt.rttvar_s == pytest.approx(0.75 * 0.1 + 0.25 * 0.1)
    assert rt.srtt_s == pytest.approx(0.875 * 0.2 + 0.125 * 0.1)
    fast = RoundTrip()
    for _ in range(50):
        fast.sample(0.002)
    assert fast.rto_s == RTO_MIN_S  # loopback: the floor
    slow = RoundTrip()
    slow.sample(5.0)
    assert slow.rto_s == RTO_MAX_S


@pytest.fixture(scope="module")
def lossy_fleet():
    """12 PX4 vehicles with 20 % loss each way, and a fleet that has heard them all."""
    n = 12
    port = free_udp_ports(n)[0]
    fleet = open_fleet(udp=[f"127.0.0.1:{port}-{port + n - 1}"])
    cfg = EmulatorConfig(n_vehicles=n, flavor="px4", base_port=port, seed=7,
                         faults=FaultConfig(loss_up=0.2, loss_down=0.2))
    emu = Emulator(cfg)
    emu.start()
    try:
        end = time.monotonic() + 20.0
        while len(fleet.vehicles) < n and time.monotonic() < end:
            fleet.poll(0.05)
        assert len(fleet.vehicles) == n
        yield emu, fleet
    finally:
        fleet.close()
        emu.stop()


@pytest.mark.timeout(120)
def test_twelve_vehicles_at_twenty_percent_loss_set_and_read_back(lossy_fleet):
    emu, fleet = lossy_fleet
    keys = sorted(fleet.vehicles)
    autopilots = [fleet.vehicles[k].autopilot.name for k in keys]
    names = [fleet.vehicles[k].name() for k in keys]
    for run in range(2):
        with FleetParams(fleet) as p:
            lim = read_fleet_limits(p, keys)
            assert lim.missing == ()
            alts = [15.0 + 3.0 * ((i + run) % len(keys)) for i in range(len(keys))]
            checks = apply_failsafe(p, keys, autopilots, names,
                                    LinkLossPolicy("rtl", timeout_s=1.0 + run), alts)
            assert [c.problem() for c in checks if not c.ok] == []
            assert all(p.failed(k) == {} for k in keys)
            assert p.last_batch_s < 15.0
            # the round trip was measured (loopback: a few ms) and the timeout follows it
            assert all(p.round_trip[k].rto_s < RTO_INITIAL_S for k in keys)
        # what the vehicles hold is what was set (the emulator's own table)
        for i in range(len(keys)):
            assert emu.params.values[i]["RTL_RETURN_ALT"] == alts[i]
            assert emu.params.values[i]["COM_OF_LOSS_T"] == 1.0 + run
    assert fleet.messages_lost() > 0  # the loss was real


@pytest.mark.timeout(60)
def test_what_fails_after_the_retries_is_named_per_vehicle(lossy_fleet):
    _, fleet = lossy_fleet
    keys = sorted(fleet.vehicles)[:2]
    with FleetParams(fleet) as p:
        p.read({keys[0]: ["NO_SUCH_PARAM", "COM_OF_LOSS_T"], keys[1]: ["COM_OF_LOSS_T"]},
               timeout_s=3.0)
        why = p.failed(keys[0])
        assert list(why) == ["NO_SUCH_PARAM"]  # both autopilots ignore an unknown name
        assert why["NO_SUCH_PARAM"].startswith("no PARAM_VALUE after ")
        tries = int(why["NO_SUCH_PARAM"].split()[3])
        assert 5 <= tries <= MAX_ATTEMPTS  # re-sent on its own timeout, not once per batch
        assert p.failed(keys[1]) == {}
        p.set({keys[1]: {"NOT_A_PARAM": 1.0, "COM_OF_LOSS_T": 2.5}}, timeout_s=10.0)
        assert list(p.failed(keys[1])) == ["NOT_A_PARAM"]
        assert "type is unknown" in p.failed(keys[1])["NOT_A_PARAM"]
        assert p.get(keys[1], "COM_OF_LOSS_T") == 2.5
        # the total time bounds a batch: what was not answered by then is named
        t0 = fleet.clock()
        p.read({keys[0]: ["NO_SUCH_PARAM"]}, timeout_s=0.5)
        assert fleet.clock() - t0 < 1.0
        assert "NO_SUCH_PARAM" in p.failed(keys[0])
        assert np.isfinite(p.last_batch_s)


@pytest.mark.timeout(60)
def test_a_silent_vehicle_is_not_taken_for_one_without_the_parameter(lossy_fleet):
    """Nothing answered vouches for nothing: a read of a silenced vehicle does not give up after
    the few tries (MIN_READ_ATTEMPTS) that do on a link that answers; it runs to the bound."""
    emu, fleet = lossy_fleet
    key = sorted(fleet.vehicles)[-1]
    emu.silence(len(fleet.vehicles) - 1)  # its radio dies (last test of the module)
    with FleetParams(fleet) as p:
        p.read({key: ["COM_OF_LOSS_T"]}, timeout_s=2.0)
        why = p.failed(key)["COM_OF_LOSS_T"]
    assert why.startswith("no PARAM_VALUE after ") and why.endswith("in 2.0 s"), why
    assert p.last_batch_s >= 1.95  # given up by the bound, not after MIN_READ_ATTEMPTS tries
    assert int(why.split()[3]) >= 2  # re-sent meanwhile (backing off: nothing vouched for them)
