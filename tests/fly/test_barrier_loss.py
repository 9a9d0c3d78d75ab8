"""The issue's antipodal swap with ``method: barrier`` flown on the emulator through a lossy link:
20 % packet loss each way and 50 ms latency each way, both flavours; the emulator's ground truth
keeps every pair at least rho_min apart.

The emulator runs at speedup 2 to keep the wall time down; its loss is per packet (faithful at any
speedup) and its latency is wall-clock, so it is set to 25 ms of wall time: 50 ms of show time.

The show keeps its own link-loss policy (rtl, 1 s): ArduCopter's GCS failsafe acts after
FS_GCS_TIMEOUT (3 s) without a ground-station HEARTBEAT, and fly sends one every 0.25 s, so 20 %
loss would have to drop twelve in a row (0.2^12). At 1 Hz it dropped all three of a window about
eight times a 12-vehicle flight, and the vehicles returned to launch during takeoff.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from flyharness import fly_sitl, min_true_distance

from showctl.flight import events as ev
from showctl.flight.sequence import FlyConfig

ROOT = Path(__file__).resolve().parents[2]
BARRIER = ROOT / "shows" / "antipodal_12_barrier.yaml"
SPEEDUP = 2.0
LATENCY_SHOW_S = 0.05


@pytest.mark.timeout(300)
@pytest.mark.parametrize("flavor", ["px4", "ardupilot"])
def test_lossy_barrier_swap_keeps_rho_min_in_the_truth(flavor):
    from sitl import FaultConfig

    faults = FaultConfig(loss_up=0.2, loss_down=0.2,
                         latency_ms=1000.0 * LATENCY_SHOW_S / SPEEDUP)
    # a ground-station loss mid-swap is past every firmware policy (the link-loss forecast
    # says so): named to fly anyway, as in the lossless test
    run = fly_sitl(BARRIER, flavor=flavor, speedup=SPEEDUP, faults=faults,
                   config=FlyConfig(ignore_checks=("link_loss",)))
    assert run.report is not None, run.error
    assert run.of(ev.ShowStarted), run.error  # armed and flew: the gate passed under loss
    rep = run.report
    assert rep["messages_lost"] > 0
    assert rep["preflight"]["response"]["loss"] > 0.1  # the filter allowed for the loss
    assert min_true_distance(run.truth) >= 1.0  # rho_min, the emulator's truth
    # flown to its end and landed (degraded, not aborted, when a loaded machine's late loop
    # leaves a vehicle stale for over 1 s: the separation above is what is claimed)
    assert rep["outcome"] in ("completed", "degraded"), rep["reasons"]
