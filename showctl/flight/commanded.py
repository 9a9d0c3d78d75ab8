"""Setpoints with authority: a per-drone commanded state streamed as full-state setpoints.

``--setpoint full-state`` (the default). The vehicle's own position controller closes the inner
loop; the ground-side law only plans. Per drone the ground keeps a commanded state ``(p_c, v_c)``
(show frame ENU, lifted, m and m/s) that integrates the law's acceleration ``u`` exactly (a double
integrator: ``p_c += v_c dt + u dt^2 / 2``, ``v_c += u dt``) and streams it as position +
velocity + acceleration (SET_POSITION_TARGET_LOCAL_NED type_mask 3072 in each vehicle's own local
NED frame), the pattern of Crazyswarm's full-state setpoints.

* **A model of the vehicle and the law on measured states** (a Smith predictor): the vehicle
  follows its setpoint about ``response_lag_s`` late (the autopilot object's figure: PX4 about
  0.55 s, ArduCopter about 0.1 s, measured on the recorded traces), so the model says it is at the
  setpoint streamed that long ago. The measured position (predicted forward by its telemetry age,
  measured at run time: the link's latency) minus the model is the *mismatch*; the law acts on
  the commanded state plus the mismatch low-passed over :data:`MISMATCH_TAU_S`. When the model
  holds the law sees the undelayed commanded state (the designed closed loop); drift, wind, a
  wrong lag or a vehicle that cannot follow reach the law, its neighbours included, through the
  mismatch.
* **Lead**: the streamed state is the commanded state extrapolated by the lag at constant
  acceleration (``p_c + v_c L + u L^2 / 2``, ``v_c + u L`` within the speed limits, ``u``), so
  the vehicle is where the commanded state is *now*.
* **Re-sync with hysteresis**: where the mismatch exceeds ``resync_m`` the commanded state and its
  model are shifted towards the vehicle until it is ``resync_to_m``, its velocity set to the
  measured one (the filtered mismatch shifted back, so the law sees no jump); between the two
  bounds nothing happens. A stuck or blown-away vehicle cannot wind the commanded state up.
* **Limits**: ``u`` is saturated again against the commanded velocity (the law saturated it
  against the state it was given), so ``v_c`` stays within the show's limits.
* **Safety filter** (``avoidance.method: barrier``): the law's own filter acts on the states the
  law sees (the commanded ones, corrected by measurement); a second filter with the show's
  parameters (its lag and latency) acts on the measured states, so a command must be safe for
  both.

See ``docs/architecture.md`` for the stability argument. Pure numpy apart from
:class:`FullStateSender`, which only hands messages to the fleet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from showctl.control.law import LimitParams, saturate
from showctl.control.safety import BarrierParams, barrier_filter
from showctl.frames import show_to_ned

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

RESYNC_M = 2.0
"""The commanded position is re-synced when it is farther than this from the measured one, m."""
RESYNC_TO_M = 0.5
"""... and pulled back to this distance from it (the hysteresis band is between the two), m."""
MISMATCH_TAU_S = 1.0
"""Time constant of the low-pass filter on the measured mismatch the law sees, s: the mismatch
path corrects slow disturbances (drift, wind, a vehicle that cannot follow) and stays far below
the bandwidth a lag of ``response_lag_s`` allows, whatever the lag's true shape."""
BIAS_TAU_S = 0.2
"""Low-pass time constant of the velocity-estimate bias estimate, s: a vehicle flies on its
estimated velocity, and where that estimate drifts from the rate of its reported position (PX4
SIH's estimator walk, recorded) the streamed velocity adds the difference, so the vehicle's true
velocity is the commanded one."""
MAX_STEP_S = 0.5
"""A tick's step is the show time since the last one, at most this (a stalled loop does not
integrate the commanded state over the stall in one step), s."""
MAX_AGE_PREDICTION_S = 0.5
"""Telemetry ages are compensated up to this (older states are stale: predicted elsewhere), s."""
MEASURED_FILTER_LAG_S = 0.0
"""The velocity-loop lag the filter on the measured states predicts with, s. The streamed state
leads the commanded one by each vehicle's response lag, so the lag is taken out: a change of
the commanded acceleration reaches the vehicle through the setpoint's acceleration
feed-forward and its led velocity, at once (the fitted PX4 flavour, driven through the lead by
random acceleration steps: 2.5 s predictions from the vehicle's state off by 0.68 m at the
median with no lag, 2.63 m with the autopilot's 0.55 s). With the autopilot's lag the filter
foresaw a velocity still building that the vehicle never flew, read its all-brake fallback as
unsafe and let commands through that did no worse than braking (the lossy antipodal swap: true
minimum 0.76 m in a replay against the fitted vehicles, 0.78 m on the emulator). The latency
stays the fleet's measured one."""
TRACKING_ALLOWANCE_M = 0.15
"""How far a vehicle may stand off where the model says it is, m, allowed for (not proven) by
the filter on the measured states: twice this (both drones of a pair) is added to its
``margin_m``. The median of ``|mismatch|`` over the lossy antipodal swap on the fitted
vehicles (PX4 0.145-0.179 m in replays; at the fast closest passes it reaches 1 m, more than
any margin that leaves the swap room to finish)."""


@dataclass(frozen=True)
class FullStateSetpoints:
    """One tick of full-state setpoints (show frame ENU, lifted).

    Attributes
    ----------
    pos_enu_m, vel_enu_m_s, accel_enu_m_s2
        ``(N, 3)`` what is streamed: the commanded state extrapolated by each vehicle's
        response lag (m, m/s), and the acceleration (m/s^2).
    cmd_pos_enu_m, cmd_vel_enu_m_s
        ``(N, 3)`` the commanded state itself (m, m/s).
    full
        ``(N,)`` drones that get the full state; the others (stale, held) a zero velocity.
    resynced
        ``(N,)`` drones whose commanded state was re-synced this tick.
    rgb
        ``(N, 3)`` LED colours or None.
    """

    pos_enu_m: FloatArray
    vel_enu_m_s: FloatArray
    accel_enu_m_s2: FloatArray
    cmd_pos_enu_m: FloatArray
    cmd_vel_enu_m_s: FloatArray
    full: BoolArray
    resynced: BoolArray
    rgb: npt.NDArray[Any] | None = None


def measured_barrier_params(barrier: BarrierParams) -> BarrierParams:
    """The parameters of the filter on the measured states from the law's ``barrier``: the
    vehicles' response without the lag the lead takes out (:data:`MEASURED_FILTER_LAG_S`; the
    latency and the loss kept), and ``2 TRACKING_ALLOWANCE_M`` more margin."""
    return replace(barrier, response=replace(barrier.response, lag_s=MEASURED_FILTER_LAG_S),
                   margin_m=barrier.margin_m + 2.0 * TRACKING_ALLOWANCE_M)


def predict_measured(
    pos_m: FloatArray, vel_m_s: FloatArray, age_s: FloatArray, stale: BoolArray
) -> FloatArray:
    """Measured positions ``(N, 3)`` predicted to now by their telemetry age ``(N,)`` s (at most
    :data:`MAX_AGE_PREDICTION_S`); ``stale`` rows are returned as given (already predicted)."""
    h = np.clip(np.nan_to_num(age_s, nan=0.0), 0.0, MAX_AGE_PREDICTION_S)
    h = np.where(stale, 0.0, h)
    out: FloatArray = pos_m + vel_m_s * h[:, None]
    return out


def clip_velocity(v_m_s: FloatArray, limits: LimitParams) -> FloatArray:
    """``(N, 3)`` velocities within the horizontal, vertical and total speed limits."""
    out = np.array(v_m_s, dtype=float)
    xy = np.hypot(out[:, 0], out[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(xy > limits.max_horizontal_speed_m_s,
                     limits.max_horizontal_speed_m_s / np.maximum(xy, 1e-12), 1.0)
    out[:, :2] *= s[:, None]
    out[:, 2] = np.clip(out[:, 2], -limits.max_vertical_speed_m_s, limits.max_vertical_speed_m_s)
    tot = np.linalg.norm(out, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        st = np.where(tot > limits.max_speed_m_s, limits.max_speed_m_s / np.maximum(tot, 1e-12),
                      1.0)
    out *= st[:, None]
    return out


class VelocityBias:
    """Each vehicle's velocity-estimate bias: reported velocity minus the rate of the reported
    position between two distinct samples, low-passed over ``tau_s`` (m/s, the frame of the
    inputs). A vehicle flies on its estimated velocity, so a velocity setpoint plus this bias
    moves it as asked (PX4 SIH's estimator walk, recorded). Samples are told apart by their
    time, so a repeated sample or a late loop tick does not corrupt the rate.
    """

    def __init__(self, n: int, tau_s: float = BIAS_TAU_S) -> None:
        self.tau_s = float(tau_s)
        self.bias_m_s = np.zeros((n, 3))
        self._p = np.full((n, 3), np.nan)
        self._t = np.full(n, np.nan)

    def update(self, pos_m: FloatArray, vel_m_s: FloatArray, sample_t_s: FloatArray,
               ok: BoolArray) -> FloatArray:
        """Take the ``(N, 3)`` positions and velocities sampled at ``sample_t_s`` ``(N,)`` (s,
        any clock) of the ``ok`` drones; returns the ``(N, 3)`` bias (zero where never known)."""
        dt = sample_t_s - self._t
        new = ok & np.isfinite(pos_m).all(axis=1) & np.isfinite(vel_m_s).all(axis=1)
        fresh = new & np.isfinite(dt) & (dt > 1e-4) & np.isfinite(self._p).all(axis=1)
        if fresh.any() and self.tau_s > 0:
            d = dt[fresh]
            rate = (pos_m[fresh] - self._p[fresh]) / d[:, None]
            k = (1.0 - np.exp(-d / self.tau_s))[:, None]
            b = self.bias_m_s[fresh]
            self.bias_m_s[fresh] = b + (vel_m_s[fresh] - rate - b) * k
        moved = new & ~(np.isfinite(dt) & (dt <= 1e-4))
        self._p[moved] = pos_m[moved]
        self._t[moved] = sample_t_s[moved]
        self.bias_m_s[~ok] = 0.0
        self._p[~ok] = np.nan
        self._t[~ok] = np.nan
        return self.bias_m_s


class CommandedState:
    """The per-drone commanded state and its Smith predictor (see the module docstring).

    Parameters
    ----------
    n
        Number of drones.
    limits
        The law's limits (the commanded velocity stays within them).
    lag_s
        ``(N,)`` each vehicle's response lag (its autopilot's ``response_lag_s``), s.
    dt_s
        Loop period, s.
    barrier
        The law's :class:`~showctl.control.safety.BarrierParams` (``method: barrier``), or None:
        a second filter with them acts on the measured states.
    mismatch_tau_s
        Low-pass time constant of the mismatch the law sees, s (0: unfiltered).
    trim_tau_s
        ``(N,)`` (or one) integral time of the trim, s (0: none; the autopilot's
        ``position_trim_s``): the streamed position is corrected by the integral of the mismatch,
        so a vehicle that settles off its setpoint is brought onto the commanded state.
    bias_tau_s
        Low-pass time constant of the velocity-estimate bias estimate, s (0: none).
    resync_m, resync_to_m
        Re-sync bound and the distance it pulls back to, m (``0 <= resync_to_m < resync_m``).

    Attributes
    ----------
    pos_m, vel_m_s
        ``(N, 3)`` the commanded state, show frame ENU lifted (NaN where not live).
    live
        ``(N,)`` drones whose commanded state is running (reset when a drone leaves the show's
        consensus, re-initialised from its measured state when it comes back).
    mismatch_m
        ``(N, 3)`` measured position minus where the model said the vehicle would be, m.
    resyncs
        ``(N,)`` re-syncs so far.
    max_mismatch_m
        Largest ``|mismatch|`` seen, m.
    """

    def __init__(
        self,
        n: int,
        limits: LimitParams,
        lag_s: FloatArray | None = None,
        dt_s: float = 0.05,
        *,
        barrier: BarrierParams | None = None,
        resync_m: float = RESYNC_M,
        resync_to_m: float = RESYNC_TO_M,
        mismatch_tau_s: float = MISMATCH_TAU_S,
        trim_tau_s: float | FloatArray = 0.0,
        bias_tau_s: float = BIAS_TAU_S,
    ) -> None:
        if not 0.0 <= resync_to_m < resync_m:
            raise ValueError(f"expected 0 <= resync_to_m < resync_m, got {resync_to_m}, "
                             f"{resync_m}")
        self.n = int(n)
        self.limits = limits
        self.dt_s = float(dt_s)
        self.t_s: float | None = None
        """Show time of the last tick, s (None before the first)."""
        self.step_s = self.dt_s
        """The last tick's step: the show time since the tick before (the loop period when the
        loop keeps up, longer after an overrun), s. Every integration uses it."""
        lag = np.zeros(self.n) if lag_s is None else np.asarray(lag_s, dtype=float)
        self.lag_s = np.clip(np.nan_to_num(lag), 0.0, 5.0)
        self.delay_ticks = np.rint(self.lag_s / self.dt_s).astype(np.int64)
        self.resync_m = float(resync_m)
        self.resync_to_m = float(resync_to_m)
        self.pos_m = np.full((self.n, 3), np.nan)
        self.vel_m_s = np.zeros((self.n, 3))
        self.live = np.zeros(self.n, dtype=bool)
        self.mismatch_m = np.zeros((self.n, 3))
        self.mismatch_tau_s = float(mismatch_tau_s)
        self.filtered_mismatch_m = np.zeros((self.n, 3))
        """``(N, 3)`` the mismatch low-passed with ``mismatch_tau_s``: what the law sees, m."""
        self.bias_tau_s = float(bias_tau_s)
        self.bias_m_s = np.zeros((self.n, 3))
        """``(N, 3)`` the vehicles' velocity-estimate bias: reported velocity minus the rate of
        the reported position, low-passed over ``bias_tau_s``, m/s."""
        self._last_x = np.full((self.n, 3), np.nan)
        self.trim_tau_s = np.broadcast_to(np.asarray(trim_tau_s, dtype=float), (self.n,)).copy()
        self.trim_m = np.zeros((self.n, 3))
        """``(N, 3)`` the trim added to the streamed position (``|trim| <= resync_to_m``), m."""
        self.resyncs = np.zeros(self.n, dtype=np.int64)
        self.max_mismatch_m = 0.0
        depth = int(self.delay_ticks.max(initial=0)) + 3
        # streamed (pos, vel) of the last ticks and their show times, newest last: the model of
        # where each vehicle is
        self._hist_p = np.full((depth, self.n, 3), np.nan)
        self._hist_v = np.zeros((depth, self.n, 3))
        self._hist_t = np.full(depth, -np.inf)
        self._rows = np.arange(self.n)
        self.filter = None
        """The filter on the measured states (``barrier``: the law's parameters with
        :data:`MEASURED_FILTER_LAG_S` and the margin of :data:`TRACKING_ALLOWANCE_M`; compiled
        with numba, the same commands: ``tests/kernel/test_barrier_kernel.py``), or None."""
        if barrier is not None:
            self.filter = barrier_filter(measured_barrier_params(barrier), self.n)

    def model(self) -> tuple[FloatArray, FloatArray]:
        """Where each vehicle should be now, ``(N, 3)`` m and m/s: the setpoint streamed its
        lag (plus the loop period it was sent in) ago, by show time, so late ticks do not shift
        the model (the oldest one kept when none is that old)."""
        now = self._hist_t[-1] + self.step_s if self.t_s is None else self.t_s
        target = now - self.lag_s - self.dt_s + 1e-6
        idx = np.searchsorted(self._hist_t, target, side="right") - 1
        idx = np.clip(idx, 0, self._hist_t.shape[0] - 1)
        return self._hist_p[idx, self._rows], self._hist_v[idx, self._rows]

    def _tick(self, t_s: float | None) -> None:
        """Advance the clock to show time ``t_s`` (None: one loop period)."""
        last = self.t_s
        now = (self.dt_s if last is None else last + self.dt_s) if t_s is None else float(t_s)
        self.step_s = self.dt_s if last is None else min(max(now - last, 1e-3), MAX_STEP_S)
        self.t_s = now

    def sync(self, pos_m: FloatArray, vel_m_s: FloatArray, active: BoolArray,
             t_s: float | None = None) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Start, stop and re-sync the commanded states against the measured ``(N, 3)`` states
        (predicted to now by their telemetry age) at show time ``t_s`` (s; None: one loop
        period after the last tick). Starts the tick: :meth:`advance` and :meth:`lead` follow.

        Returns
        -------
        law_pos_m, law_vel_m_s
            ``(N, 3)`` the states the law acts on: the commanded state plus the measured
            mismatch (the Smith predictor); the measured state where not live.
        resynced
            ``(N,)`` drones re-synced this tick.
        """
        self._tick(t_s)
        dt = self.step_s
        act = np.asarray(active, dtype=bool) & np.isfinite(pos_m).all(axis=1) & np.isfinite(
            vel_m_s).all(axis=1)
        new = act & ~self.live
        if new.any():
            self.pos_m[new] = pos_m[new]
            self.vel_m_s[new] = vel_m_s[new]
            self._hist_p[:, new] = pos_m[new]
            self._hist_v[:, new] = vel_m_s[new]
            self.filtered_mismatch_m[new] = 0.0
            self.trim_m[new] = 0.0
        self.live = act
        self.pos_m[~act] = np.nan
        self.vel_m_s[~act] = 0.0
        if self.bias_tau_s > 0:
            rate = (pos_m - self._last_x) / dt
            ok = act & np.isfinite(rate).all(axis=1)
            kb = 1.0 - math.exp(-dt / self.bias_tau_s)
            b = self.bias_m_s
            self.bias_m_s = np.where(ok[:, None], b + (vel_m_s - rate - b) * kb,
                                     np.where(act[:, None], b, 0.0))
            self._last_x = np.where(act[:, None], pos_m, np.nan)
        mp, mv = self.model()
        gap = np.where(act[:, None], pos_m - mp, 0.0)
        d = np.linalg.norm(gap, axis=1)
        out = act & (d > self.resync_m)
        if out.any():  # pull the commanded state (and its model) back to resync_to_m
            shift = gap[out] * (1.0 - self.resync_to_m / d[out])[:, None]
            self.pos_m[out] += shift
            self.vel_m_s[out] = vel_m_s[out]
            self._hist_p[:, out] += shift
            self._hist_v[:, out] = vel_m_s[out]
            self.resyncs[out] += 1
            self.trim_m[out] = 0.0
            self.filtered_mismatch_m[out] -= shift  # the law sees no jump
            mp, mv = self.model()
            gap = np.where(act[:, None], pos_m - mp, 0.0)
        if act.any():
            self.max_mismatch_m = max(self.max_mismatch_m, float(d[act].max()))
        self.mismatch_m = gap
        k = 1.0 - math.exp(-dt / self.mismatch_tau_s) if self.mismatch_tau_s > 0 else 1.0
        fm = self.filtered_mismatch_m
        self.filtered_mismatch_m = np.where(act[:, None], fm + (gap - fm) * k, 0.0)
        on = self.trim_tau_s > 0
        if on.any():  # integral of the mismatch, bounded (a stuck vehicle re-syncs)
            rate = np.where(on, dt / np.where(on, self.trim_tau_s, 1.0), 0.0)
            trim = self.trim_m - gap * rate[:, None]
            tn = np.linalg.norm(trim, axis=1, keepdims=True)
            trim = trim * np.minimum(1.0, self.resync_to_m / np.maximum(tn, 1e-12))
            self.trim_m = np.where(act[:, None], trim, 0.0)
        law_p = np.where(act[:, None], self.pos_m + self.filtered_mismatch_m, pos_m)
        law_v = np.where(act[:, None], self.vel_m_s, vel_m_s)
        return law_p, law_v, out

    def advance(self, accel_m_s2: FloatArray, pos_m: FloatArray, vel_m_s: FloatArray,
                lift_m: FloatArray) -> FloatArray:
        """Integrate the live drones' commanded state over one tick with the law's ``(N, 3)``
        acceleration (saturated against the commanded velocity; with ``method: barrier`` then
        filtered on the measured ``pos_m``, ``vel_m_s``); returns the acceleration used, m/s^2
        (zero where not live). Integrated over the tick's step (:attr:`step_s`)."""
        dt = self.step_s
        live = self.live
        a = np.where(live[:, None], np.nan_to_num(accel_m_s2), 0.0)
        v = np.where(live[:, None], self.vel_m_s, 0.0)
        a, _ = saturate(a, v, dt, self.limits)
        if self.filter is not None:
            # the measured velocity less its estimated bias (PX4's estimate walks 0.24-0.28 m/s
            # off the truth at the median): the filter predicts each drone by its age with it
            a = self.filter.filter(pos_m - lift_m, vel_m_s - np.nan_to_num(self.bias_m_s), a,
                                   dt, fresh=live)
        a = np.where(live[:, None], a, 0.0)
        self.pos_m = self.pos_m + v * dt + 0.5 * a * dt * dt
        self.vel_m_s = clip_velocity(v + a * dt, self.limits)
        return a

    def lead(self, accel_m_s2: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The commanded state extrapolated by each drone's response lag at constant
        acceleration (remembered as the model of where the vehicle will be), plus the trim: the
        ``(pos_m, vel_m_s)`` ``(N, 3)`` to stream (velocity within the limits)."""
        lag = self.lag_s[:, None]
        pos = self.pos_m + self.vel_m_s * lag + 0.5 * accel_m_s2 * lag * lag
        vel = clip_velocity(self.vel_m_s + accel_m_s2 * lag, self.limits)
        self._hist_p = np.roll(self._hist_p, -1, axis=0)
        self._hist_v = np.roll(self._hist_v, -1, axis=0)
        self._hist_t = np.roll(self._hist_t, -1)
        self._hist_p[-1] = pos
        self._hist_v[-1] = vel
        self._hist_t[-1] = self.dt_s if self.t_s is None else self.t_s
        return pos + self.trim_m, vel + self.bias_m_s


class Fleetlike(Protocol):
    """What :class:`FullStateSender` needs of a fleet (``showctl.link.fleet.Fleet``)."""

    vehicles: Any

    def send_setpoints(self, keys: Any, vel_ned_m_s: FloatArray, accel_ned_m_s2: FloatArray,
                       kind: str) -> None: ...

    def send_full_state(self, keys: Any, pos_ned_m: FloatArray, vel_ned_m_s: FloatArray,
                        accel_ned_m_s2: FloatArray) -> None: ...


class FullStateSender:
    """Streams :class:`FullStateSetpoints` to the vehicles (the fleet's I/O, nothing else).

    Full-state drones get position + velocity + acceleration in their own local NED frame:
    ``pos_ned = show_to_ned(p - offset_show_m)`` (the vehicle's frozen offset), velocity and
    acceleration rotated, through the fleet's ``send_full_state(keys, pos_ned, vel_ned,
    acc_ned)`` (``Fleet``: SET_POSITION_TARGET_LOCAL_NED type_mask 3072; MAVSDK:
    ``Offboard.set_position_velocity_acceleration_ned``). Held drones (and any without an
    offset) get a zero velocity setpoint, as in the other modes.
    """

    def __init__(self, fleet: Fleetlike, keys: list[Any], heading_deg: float) -> None:
        self.fleet = fleet
        self.keys = list(keys)
        self.heading_deg = float(heading_deg)

    def offsets_m(self) -> FloatArray:
        """``(N, 3)`` each vehicle's offset into the show frame (NaN when unknown), m."""
        out = np.full((len(self.keys), 3), np.nan)
        for k, key in enumerate(self.keys):
            off = self.fleet.vehicles[key].offset_show_m
            if off is not None:
                out[k] = off
        return out

    def send(self, sp: FullStateSetpoints, enabled: BoolArray) -> None:
        """One setpoint per ``enabled`` drone."""
        h = self.heading_deg
        off = self.offsets_m()
        pos_ned = show_to_ned(sp.pos_enu_m - off, h)
        full = enabled & sp.full & np.isfinite(pos_ned).all(axis=1)
        hold = enabled & ~full
        if full.any():
            idx = np.flatnonzero(full)
            keys = [self.keys[k] for k in idx.tolist()]
            p = pos_ned[idx]
            v = np.nan_to_num(show_to_ned(sp.vel_enu_m_s[idx], h))
            a = np.nan_to_num(show_to_ned(sp.accel_enu_m_s2[idx], h))
            self.fleet.send_full_state(keys, p, v, a)
        if hold.any():
            keys = [self.keys[k] for k in np.flatnonzero(hold).tolist()]
            z = np.zeros((len(keys), 3))
            self.fleet.send_setpoints(keys, z, z, "velocity")


def trim_times_s(autopilots: list[Any]) -> FloatArray:
    """``(N,)`` each vehicle's ``position_trim_s`` (its autopilot object's figure; 0 if none)."""
    out = [float(getattr(a, "position_trim_s", 0.0)) for a in autopilots]
    return np.array([x if math.isfinite(x) and x >= 0 else 0.0 for x in out])


def response_lags_s(autopilots: list[Any]) -> FloatArray:
    """``(N,)`` each vehicle's ``response_lag_s`` (its autopilot object's figure; 0 if none)."""
    out = [float(getattr(a, "response_lag_s", 0.0)) for a in autopilots]
    return np.array([x if math.isfinite(x) and x >= 0 else 0.0 for x in out])
