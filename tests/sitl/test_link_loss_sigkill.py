"""``showctl fly`` SIGKILLed mid-show against the emulator: every vehicle carries out the show's
link-loss policy by itself (showcase_25: the layered return, the default, onto its own takeoff
spot; paper_triangle: land, where it is), lands and disarms; the ground truth's minimum distance
after the kill is preflight's forecast for that moment (10 %; on PX4, whose return flies its
walking estimate, within the range preflight states for it) and above rho_min. One flight per
(show, firmware), shared by the assertions."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from showctl.show import load_show

ROOT = Path(__file__).resolve().parents[2]
TRIANGLE = ROOT / "shows" / "paper_triangle.yaml"
SHOWCASE = ROOT / "shows" / "showcase_25.yaml"
RTL_MODE = {"px4": "AUTO.RTL", "ardupilot": "RTL"}
LAND_MODE = {"px4": "AUTO.LAND", "ardupilot": "LAND"}


@dataclass
class Killed:
    """One flight: fly killed ``loss_s`` into the show, the emulator's truth after it."""

    show: Any
    flavor: str
    action: str
    loss_s: float
    t_s: np.ndarray
    pos_m: np.ndarray  # (S, N, 3) world ENU from the kill on
    modes: set[str]
    down: bool
    home_m: np.ndarray
    rtl_alt_m: np.ndarray  # each vehicle's return height above home, as fly set it
    land_delay_s: float
    forecast: Any


def _min_distance(pos: np.ndarray) -> float:
    iu, ju = np.triu_indices(pos.shape[1], 1)
    d = np.linalg.norm(pos[:, iu] - pos[:, ju], axis=2)
    return float(d.min())


def kill_mid_show(path: Path, flavor: str, loss_s: float | None,
                  ignore: tuple[str, ...] = ()) -> Killed:
    """Fly ``path`` on the emulator, SIGKILL fly ``loss_s`` into the show (None: at the worst
    moment preflight's forecast names), wait until every vehicle is down and disarmed
    (``ignore``: fly's ``--ignore-check``)."""
    from showctl.flight.failsafe import link_loss_forecast, policy_of
    from showctl.link.sitl_adapter import emulator_config
    from sitl import Emulator, free_udp_ports

    show = load_show(path)
    fc = link_loss_forecast(show, autopilot=flavor, every_s=0.5)  # preflight's forecast
    if loss_s is None:
        loss_s = fc.loss_t_s
    n = show.n
    port = int(free_udp_ports(n)[0])
    cfg = emulator_config(show, flavor=flavor, base_port=port)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with Emulator(cfg) as emu:
        fly = subprocess.Popen(
            [sys.executable, "-m", "showctl", "fly", str(path), "--udp",
             f"127.0.0.1:{port}-{port + n - 1}", "--yes", "--flavor", flavor,
             *(["--ignore-check", ",".join(ignore)] if ignore else [])],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )
        started: list[float] = []
        lines: list[str] = []

        def read() -> None:
            assert fly.stderr is not None
            for line in fly.stderr:
                lines.append(line)
                if "show started" in line and not started:
                    started.append(emu.sim_time())

        th = threading.Thread(target=read, daemon=True)
        th.start()
        try:
            assert emu.wait_until(lambda: bool(started) or fly.poll() is not None, 300), (
                "".join(lines[-30:]))
            assert started, "".join(lines[-30:])
            emu.wait_until(lambda: emu.sim_time() >= started[0] + loss_s, 120)
            kill_t = emu.sim_time()
            fly.send_signal(signal.SIGKILL)
            fly.wait(10)
        finally:
            if fly.poll() is None:
                fly.kill()
                fly.wait()
        th.join(5)
        down = emu.wait_until(
            lambda: bool((~emu.snapshot()["armed"]).all() & emu.snapshot()["landed"].all()), 200
        )
        truth = emu.truth()
        home = emu.fleet.home_enu_m.copy()
        key = "RTL_RETURN_ALT" if flavor == "px4" else "RTL_ALT"
        scale = 1.0 if flavor == "px4" else 0.01
        alts = np.array([p[key] * scale for p in emu.params.values])
        delay_key, delay_scale = (("RTL_LAND_DELAY", 1.0) if flavor == "px4"
                                  else ("RTL_LOIT_TIME", 0.001))
        delay = float(emu.params.values[0][delay_key]) * delay_scale
    t = np.asarray(truth["t_s"], float)
    after = t >= kill_t
    return Killed(show, flavor, policy_of(show).action, kill_t - started[0], t[after],
                  np.asarray(truth["pos_enu_m"], float)[after],
                  set(np.asarray(truth["mode"])[after].ravel().tolist()), down, home, alts,
                  delay, fc)


def _check_policy_carried_out(k: Killed) -> None:
    assert k.down, "not every vehicle landed and disarmed"
    end = k.pos_m[-1]
    assert np.all(end[:, 2] < 0.05)
    if k.action == "land":  # straight down where each was
        assert LAND_MODE[k.flavor] in k.modes and RTL_MODE[k.flavor] not in k.modes, k.modes
        assert np.all(np.linalg.norm(end[:, :2] - k.pos_m[0, :, :2], axis=1) < 2.0)
        return
    assert RTL_MODE[k.flavor] in k.modes, k.modes
    # each on its own takeoff spot, after climbing to the return height fly set for it
    assert np.all(np.linalg.norm(end[:, :2] - k.home_m[:, :2], axis=1) < 1.5)
    peak = k.pos_m[:, :, 2].max(axis=0) - k.home_m[:, 2]
    assert np.allclose(peak, k.rtl_alt_m, atol=0.6), (peak, k.rtl_alt_m)
    assert k.land_delay_s >= 5.0


def _check_forecast(k: Killed) -> tuple[float, float]:
    true_min = _min_distance(k.pos_m)
    predicted = k.forecast.at(k.loss_s)
    print(f"{k.show.name} {k.flavor}: loss at show t = {k.loss_s:.2f} s (worst forecast "
          f"{k.forecast.loss_t_s:.1f} s), true min {true_min:.3f} m, forecast {predicted:.3f} m")
    assert true_min == pytest.approx(predicted, rel=0.10), (true_min, predicted)
    assert true_min > float(k.show.controller.avoidance.rho_min)
    return true_min, predicted


@pytest.fixture(scope="module", params=["px4", "ardupilot"])
def triangle(request: Any, tmp_path_factory: Any) -> Killed:
    # the paper's planar show with link_loss land (landing in place keeps its 10 m triangle;
    # the layered return, tested on showcase_25 below, would bring it to its 5 m homes)
    path = tmp_path_factory.mktemp("land") / "paper_triangle_land.yaml"
    path.write_text(TRIANGLE.read_text().replace(
        "safety:\n", "safety:\n  link_loss: {action: land}\n"))
    return kill_mid_show(path, request.param, 8.0)


@pytest.mark.timeout(300)
def test_triangle_sigkill_every_vehicle_returns_lands_and_disarms(triangle: Killed) -> None:
    _check_policy_carried_out(triangle)


@pytest.mark.timeout(300)
def test_triangle_sigkill_true_minimum_is_the_forecast(triangle: Killed) -> None:
    _check_forecast(triangle)


@pytest.fixture(scope="module", params=["px4", "ardupilot"])
def showcase(request: Any) -> Killed:
    # stock PX4 descends at 1.5 m/s (MPC_Z_VEL_MAX_DN), the sphere-to-grid move asks 1.77 m/s
    # at t = 56.6 s: fly's gate finds it (sim_speed), long after the loss this test flies
    return kill_mid_show(SHOWCASE, request.param, None, ignore=("sim_speed",))


@pytest.mark.timeout(600)
def test_showcase_sigkill_at_the_worst_moment_every_vehicle_returns(showcase: Killed) -> None:
    _check_policy_carried_out(showcase)
    assert showcase.loss_s == pytest.approx(showcase.forecast.loss_t_s, abs=0.5)
    # stacked in the sphere, yet the layers are distinct where their returns meet
    assert len(set(showcase.rtl_alt_m.tolist())) > 1


@pytest.mark.timeout(600)
def test_showcase_sigkill_true_minimum_is_the_forecast(showcase: Killed) -> None:
    if showcase.flavor == "px4":
        # Not within 10 % on PX4: the return flies each vehicle's own estimate, and PX4's walks
        # (the emulator's PX4 velocity estimate: 0.22 m/s std, tau 3 s, fitted from the recorded
        # SIH flight, which errs by 0.25-0.28 m/s; the recorded position estimate errs by another
        # 0.18-0.20 m the emulator does not model). With the walk switched off the emulator's
        # truth is the forecast within 1.2 % (3.155-3.162 m against 3.126 m, three runs); with
        # it 2.35-3.23 m over twelve runs, the closest pair (14, 15) about 2 s after the kill, at
        # the formation's own closest pass. What preflight states for PX4 is the forecast less
        # 3 sigma of the relative estimate error (showctl.preflight.live.ESTIMATE_ERROR, 1.28 m):
        # the truth must lie in that range, and above rho_min (landing in place: 1.14 m).
        from showctl.preflight.live import ESTIMATE_ERROR

        true_min = _min_distance(showcase.pos_m)
        predicted = showcase.forecast.at(showcase.loss_s)
        low = predicted - ESTIMATE_ERROR["px4"].spread_m()
        print(f"showcase_25 px4: true min {true_min:.3f} m, forecast {predicted:.3f} m, "
              f"stated range {low:.3f}-{1.1 * predicted:.3f} m")
        assert low <= true_min <= 1.10 * predicted, (true_min, low, predicted)
        assert true_min > 1.5
        return
    true_min, _ = _check_forecast(showcase)
    assert true_min > 1.5  # showcase_25's rho_min; landing in place forecasts 1.14 m


@pytest.mark.timeout(300)
def test_fly_refuses_a_policy_the_forecast_brings_below_rho_min(tmp_path: Path) -> None:
    """showcase_25 with ``link_loss: land``: the sphere lands onto itself (1.14 m < rho_min
    1.5 m), so fly refuses before arming (check ``link_loss``), nothing armed."""
    from showctl.link.sitl_adapter import emulator_config
    from sitl import Emulator, free_udp_ports

    path = tmp_path / "showcase_land.yaml"
    path.write_text(SHOWCASE.read_text().replace(
        "safety:\n", "safety:\n  link_loss: {action: land}\n"))
    show = load_show(path)
    port = int(free_udp_ports(show.n)[0])
    out = tmp_path / "fly.json"
    with Emulator(emulator_config(show, flavor="px4", base_port=port)) as emu:
        res = subprocess.run(
            [sys.executable, "-m", "showctl", "fly", str(path), "--udp",
             f"127.0.0.1:{port}-{port + show.n - 1}", "--yes", "--flavor", "px4",
             "--ignore-check", "sim_speed", "--json", str(out)],
            env=dict(os.environ, PYTHONPATH=str(ROOT)), capture_output=True, text=True,
            timeout=240)
        ever_armed = bool(np.asarray(emu.truth()["armed"]).any())
    assert res.returncode == 1, res.stderr[-2000:]
    assert "refusing to arm: a total loss of the ground station" in res.stderr
    assert "safety.link_loss.action: rtl keeps" in res.stderr
    assert not ever_armed
    report = json.loads(out.read_text())
    assert report["outcome"] == "refused"
    assert report["link_loss"]["forecast"]["verdict"] == "collision"
