"""The vehicles' own link-loss failsafes, set over PARAM_SET and read back, carried out by each
vehicle by itself once the ground station goes silent (ground truth from the emulator): PX4
COM_OF_LOSS_T + COM_OBL_RC_ACT (land, return with per-vehicle RTL_RETURN_ALT, hold), ArduCopter
FS_GCS_ENABLE + FS_GCS_TIMEOUT from the GCS HEARTBEATs (land, RTL with per-vehicle RTL_ALT,
brake). The return heights are set again in flight, as fly switches them per formation: both
firmwares read them when they enter RTL (PX4 RTL::on_activation computes the return altitude,
ArduCopter ModeRTL::init builds the path), so a loss returns at the heights set last."""

from __future__ import annotations

import struct
import threading
import time
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavc
from sitl_gcs import Gcs

from sitl import Emulator, free_udp_ports

ARM = mavc.MAV_CMD_COMPONENT_ARM_DISARM
SET_MODE = mavc.MAV_CMD_DO_SET_MODE
CUSTOM = mavc.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
N = 3
SPEEDUP = 2.0  # COM_OF_LOSS_T 1 s sim = 0.5 s wall: a loaded machine must not trip it early
NORTH_M = 5.0  # the vehicles fly this far north of home before the link dies
ALT_M = 5.0


def set_param(emu: Emulator, g: Gcs, sysid: int, name: str, value: float) -> None:
    """PARAM_SET as the autopilot encodes it, and check the PARAM_VALUE read back."""
    ptype = emu.params.spec[name][1]
    wire = float(value)
    if ptype != mavc.MAV_PARAM_TYPE_REAL32 and emu.params.bytewise:
        wire = struct.unpack("<f", struct.pack("<i", int(value)))[0]
    g.mav.param_set_send(sysid, 1, name.encode(), wire, ptype)
    got = g.wait("PARAM_VALUE", lambda m: m.param_id == name and m.get_srcSystem() == sysid, 3.0)
    assert got is not None, name
    assert got.param_value == pytest.approx(wire) and got.param_type == ptype
    g.mav.param_request_read_send(sysid, 1, name.encode(), -1)
    back = g.wait("PARAM_VALUE", lambda m: m.param_id == name and m.get_srcSystem() == sysid, 3.0)
    assert back is not None and back.param_value == pytest.approx(wire)
    assert emu.params.values[sysid - 1][name] == pytest.approx(value)


def stream(g: Gcs, wall_s: float) -> None:
    """Full-state setpoints (hold NORTH_M north, ALT_M up) to every vehicle at 20 Hz wall."""
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        for sysid in range(1, N + 1):
            g.setpoint(sysid, 3072, pos=(NORTH_M, 0.0, -ALT_M))
        g.stream_for(0.05, lambda: None, hz=1000)


class Heartbeats:
    """The ground station's HEARTBEAT at 4 Hz wall (1 Hz sim and more) until stopped."""

    def __init__(self, g: Gcs) -> None:
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, args=(g,), daemon=True)
        self.thread.start()

    def _run(self, g: Gcs) -> None:
        while not self.stop.wait(0.25):
            g.mav.heartbeat_send(mavc.MAV_TYPE_GCS, mavc.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def end(self) -> None:
        self.stop.set()
        self.thread.join(2.0)


def fly_then_lose_link(emu: Emulator, g: Gcs, flavor: str,
                       in_flight: dict[str, list[float]] | None = None
                       ) -> tuple[float, np.ndarray]:
    """Arm and fly all vehicles to their offset (``in_flight``: set these per vehicle while
    flying, setpoints still streamed), then go silent; returns the sim time of the loss and the
    true positions then (N, 3)."""
    assert emu.wait_until(lambda: bool(np.all(emu.fleet.ekf_ok)), 5.0)
    hb = Heartbeats(g)
    if flavor == "px4":
        stream(g, 0.6)  # > 1 s sim of setpoints before OFFBOARD
        for sysid in range(1, N + 1):
            assert g.ack(sysid, ARM, 1) == 0
            for _ in range(3):  # a loaded machine can gap the stream: PX4 then refuses OFFBOARD
                got = [a.result for a in g.command(sysid, SET_MODE, CUSTOM, 6, 0, acks=2)]
                if got == [0, 0]:
                    break
                stream(g, 0.6)
            assert got == [0, 0]
    else:
        for sysid in range(1, N + 1):
            assert g.ack(sysid, SET_MODE, CUSTOM, 4) == 0
            assert g.ack(sysid, ARM, 1) == 0
            assert g.ack(sysid, mavc.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, ALT_M) == 0
        assert emu.wait_until(lambda: bool(np.all(emu.fleet.kin.pos_enu_m[:, 2] > ALT_M - 0.3)),
                              10.0)
    stream(g, 24.0 / SPEEDUP)
    for name, values in (in_flight or {}).items():
        for sysid in range(1, N + 1):
            set_param(emu, g, sysid, name, values[sysid - 1])
            stream(g, 0.05)
    stream(g, 1.0 / SPEEDUP)
    hb.end()  # the ground station dies: no setpoint, no HEARTBEAT
    with emu.lock:
        t_loss = emu.sim_time()
        pos = emu.fleet.kin.pos_enu_m.copy()
    modes_now = [v.mode for v in emu.vehicles]
    assert modes_now == ["OFFBOARD" if flavor == "px4" else "GUIDED"] * N, modes_now
    off = pos - emu.start_enu_m
    assert np.allclose(off[:, 1], NORTH_M, atol=1.0) and np.allclose(off[:, 2], ALT_M, atol=0.5)
    assert np.all(emu.fleet.armed)
    return t_loss, pos


IN_FLIGHT: dict[str, dict[str, list[float]]] = {
    "px4": {"RTL_RETURN_ALT": [9.0, 11.0, 13.0]},
    "ardupilot": {"RTL_ALT": [900.0, 1100.0, 1300.0]},
}
"""The return heights set again in flight (the vehicles return at these, not at those set
before arming)."""

CASES = [
    ("px4", "land", {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 4}, {}),
    ("px4", "rtl", {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 3, "RTL_LAND_DELAY": 4.0,
                    "RTL_CONE_ANG": 0},
     {"RTL_RETURN_ALT": [8.0, 10.0, 12.0], "RTL_DESCEND_ALT": [9.0, 7.0, 13.0]}),
    ("px4", "hold", {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 5}, {}),
    ("ardupilot", "land", {"FS_GCS_ENABLE": 5, "FS_GCS_TIMEOUT": 2.0}, {}),
    ("ardupilot", "rtl", {"FS_GCS_ENABLE": 1, "FS_GCS_TIMEOUT": 2.0, "RTL_LOIT_TIME": 4000,
                          "RTL_CONE_SLOPE": 0.0, "RTL_CLIMB_MIN": 0, "RTL_ALT_FINAL": 0},
     {"RTL_ALT": [800, 1000, 1200]}),
    ("ardupilot", "hold", {"FS_GCS_ENABLE": 7, "FS_GCS_TIMEOUT": 2.0}, {}),
]


@pytest.mark.timeout(120)
@pytest.mark.parametrize(("flavor", "policy", "common", "per_vehicle"), CASES,
                         ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_link_loss_policy_carried_out_by_each_vehicle(
        emu_factory: Any, flavor: str, policy: str, common: dict[str, float],
        per_vehicle: dict[str, list[float]]) -> None:
    port = free_udp_ports(1)[0]
    emu, (g,) = emu_factory(n=N, flavor=flavor, shared_port=port, networks=1, speedup=SPEEDUP,
                            gps_fix_delay_s=0.2, ekf_ready_delay_s=0.4, spacing_m=6.0)
    for sysid in range(1, N + 1):
        for name, value in common.items():
            set_param(emu, g, sysid, name, value)
        for name, values in per_vehicle.items():
            set_param(emu, g, sysid, name, values[sysid - 1])
    again = IN_FLIGHT[flavor] if policy == "rtl" else None
    t_loss, pos_loss = fly_then_lose_link(emu, g, flavor, again)
    home = emu.fleet.home_enu_m.copy()
    if policy == "hold":
        assert emu.wait_until(lambda: emu.sim_time() > t_loss + 12.0, 10.0)
        hold = "AUTO.LOITER" if flavor == "px4" else "BRAKE"
        assert [v.mode for v in emu.vehicles] == [hold] * N
        assert all(v.armed for v in emu.vehicles)
        moved = np.linalg.norm(emu.fleet.kin.pos_enu_m - pos_loss, axis=1)
        assert np.all(moved < 1.0), moved
        return
    assert emu.wait_until(lambda: not any(v.armed for v in emu.vehicles), 60.0)
    t_off = emu.sim_time()
    assert emu.wait_until(lambda: emu.sim_time() > t_off + 0.5, 2.0)  # a truth sample after
    hist = emu.truth()
    after = hist["t_s"] > t_loss
    end = hist["pos_enu_m"][-1]
    assert np.all(end[:, 2] < 0.05)  # all on the ground, disarmed
    assert not np.any(hist["armed"][-1])
    if policy == "land":
        assert np.all(np.linalg.norm(end[:, 0:2] - pos_loss[:, 0:2], axis=1) < 1.0)
        assert set(hist["mode"][after][:, 0]) >= {"AUTO.LAND" if flavor == "px4" else "LAND"}
    else:
        assert again is not None
        alts = np.array(again["RTL_RETURN_ALT"] if flavor == "px4"
                        else [a / 100.0 for a in again["RTL_ALT"]])
        peak = hist["pos_enu_m"][after][:, :, 2].max(axis=0)
        assert np.allclose(peak, alts, atol=0.5), peak  # each at its own return altitude
        assert np.all(np.linalg.norm(end[:, 0:2] - home[:, 0:2], axis=1) < 1.5)
        assert set(hist["mode"][after][:, 0]) >= {"AUTO.RTL" if flavor == "px4" else "RTL"}
        # over home: PX4 descends to RTL_DESCEND_ALT (if lower) and waits RTL_LAND_DELAY there,
        # ArduCopter loiters RTL_LOIT_TIME at the return altitude; then each lands
        loiter = (np.minimum(alts, per_vehicle["RTL_DESCEND_ALT"]) if flavor == "px4" else alts)
        t_after, p_after = hist["t_s"][after], hist["pos_enu_m"][after]
        for i in range(N):
            near = np.linalg.norm(p_after[:, i, 0:2] - home[i, 0:2], axis=1) < 1.0
            over = near & (np.abs(p_after[:, i, 2] - loiter[i]) < 0.3)
            assert over.any(), (i, loiter[i])
            below = np.nonzero(near & (p_after[:, i, 2] < loiter[i] - 0.5))[0]
            assert len(below), i
            waited = t_after[below[0]] - t_after[np.nonzero(over)[0][0]]
            assert 4.0 <= waited <= 6.5, (i, waited)


# ---- per-formation return heights, switched in flight (fly SIGKILLed after a switch) --------
@pytest.mark.timeout(400)
def test_fly_switches_the_return_heights_per_formation_and_a_loss_flies_the_new_ones() -> None:
    """``tests/preflight/data/vertical_swap.yaml`` on PX4: fly sends each formation's return
    heights as it arrives (A under B, then A over B: the order of the two heights swaps), and
    after fly is SIGKILLed with A standing over B each vehicle climbs to the height of that
    window, returns, lands and disarms; the true minimum is the forecast's for that moment."""
    from pathlib import Path

    from test_link_loss_sigkill import _check_policy_carried_out, kill_mid_show

    path = Path(__file__).resolve().parents[1] / "preflight" / "data" / "vertical_swap.yaml"
    k = kill_mid_show(path, "px4", 37.0)
    plan = k.forecast.rtl
    assert plan is not None and len(plan.windows) >= 3
    new, old = plan.heights_at(k.loss_s)
    assert old is None  # the switch into A-over-B (t = 32 s) was over when fly died
    assert new[0] > new[1] and plan.windows[1].altitudes_m[0] < plan.windows[1].altitudes_m[1]
    assert np.allclose(k.rtl_alt_m, new)  # what the vehicles held: the switched heights
    _check_policy_carried_out(k)  # each climbed to exactly those, and landed on its spot
    true_min = float(np.min(np.linalg.norm(k.pos_m[:, 0] - k.pos_m[:, 1], axis=1)))
    print(f"vertical swap px4: loss at {k.loss_s:.2f} s, true min {true_min:.3f} m, "
          f"forecast {k.forecast.at(k.loss_s):.3f} m")
    assert true_min > 3.0
    assert true_min == pytest.approx(k.forecast.at(k.loss_s), rel=0.10)
