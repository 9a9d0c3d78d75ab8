"""The formation reference h_i(t): minimum-jerk keyframe segments plus sinusoidal motions.

Between keyframe k (reached at ``t_k``, held ``hold_k``) and keyframe k+1 (reached at ``t_{k+1}``)
each offset follows the quintic minimum-jerk polynomial
``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``tau = (t - t_k - hold_k) / (t_{k+1} - t_k - hold_k)``,
whose first and second derivatives vanish at both ends: h, hdot and hddot are continuous (C2) at
every keyframe and known in closed form. Before the first keyframe the first offsets hold; after
the last, the last. Sinusoids ``A sin(2 pi (t - t0) / T + phi)`` are added on ``[t0, t1]``, with an
optional minimum-jerk envelope ramp of ``ramp_s`` at both ends (``ramp_s > 0`` keeps h C2).

All positions are show frame ENU, m; rates m/s and m/s^2. Shapes: ``(N, 3)`` per time, ``(T, N, 3)``
for sampled arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def min_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The minimum-jerk blend s(tau) and its first two derivatives in tau, tau clipped to [0, 1]."""
    x = np.clip(tau, 0.0, 1.0)
    s = x**3 * (10.0 - 15.0 * x + 6.0 * x**2)
    ds = 30.0 * x**2 * (1.0 - x) ** 2
    dds = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x)
    return s, ds, dds


@dataclass(frozen=True)
class Sinusoid:
    """A sinusoidal motion added to the offsets.

    Attributes
    ----------
    amplitude_m
        ``(N, 3)`` amplitude per drone and axis, m.
    period_s
        Period, s.
    phase_rad
        ``(N,)`` phase per drone, rad.
    t_start_s, t_end_s
        Active interval, s (``t_end_s`` may be ``inf``).
    ramp_s
        Envelope ramp duration at each end, s (0: abrupt).
    """

    amplitude_m: np.ndarray
    period_s: float
    phase_rad: np.ndarray
    t_start_s: float = 0.0
    t_end_s: float = float("inf")
    ramp_s: float = 0.0

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offsets, rates and accelerations ``(T, N, 3)`` of this motion at times ``t_s (T,)``."""
        t = np.asarray(t_s, dtype=float)[:, None]  # (T, 1)
        w = 2.0 * np.pi / self.period_s
        arg = w * (t - self.t_start_s) + self.phase_rad[None, :]  # (T, N)
        sn, cs = np.sin(arg), np.cos(arg)
        e, de, dde = self._envelope(t[:, 0])
        a = self.amplitude_m[None, :, :]
        f = sn[..., None] * a
        df = (w * cs)[..., None] * a
        ddf = (-(w**2) * sn)[..., None] * a
        e3, de3, dde3 = e[:, None, None], de[:, None, None], dde[:, None, None]
        return e3 * f, de3 * f + e3 * df, dde3 * f + 2.0 * de3 * df + e3 * ddf

    def _envelope(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        inside = (t >= self.t_start_s) & (t <= self.t_end_s)
        e = inside.astype(float)
        de = np.zeros_like(t)
        dde = np.zeros_like(t)
        if self.ramp_s > 0.0:
            r = self.ramp_s
            s1, d1, dd1 = min_jerk((t - self.t_start_s) / r)
            s2, d2, dd2 = (
                min_jerk((self.t_end_s - t) / r)
                if np.isfinite(self.t_end_s)
                else (np.ones_like(t), np.zeros_like(t), np.zeros_like(t))
            )
            e = inside * s1 * s2
            de = inside * (d1 / r * s2 - s1 * d2 / r)
            dde = inside * (dd1 / r**2 * s2 - 2.0 * d1 * d2 / r**2 + s1 * dd2 / r**2)
        return e, de, dde


@dataclass(frozen=True)
class Reference:
    """The show's formation reference h(t), show frame ENU m.

    Attributes
    ----------
    keyframe_times_s
        ``(K,)`` strictly increasing times at which each keyframe is reached, s.
    hold_s
        ``(K,)`` how long each keyframe is held before the move to the next begins, s.
    offsets_enu_m
        ``(K, N, 3)`` keyframe offsets, m.
    motions
        Sinusoids added on top.
    """

    keyframe_times_s: np.ndarray
    hold_s: np.ndarray
    offsets_enu_m: np.ndarray
    motions: tuple[Sinusoid, ...] = field(default_factory=tuple)

    @property
    def n(self) -> int:
        """Number of drones."""
        return int(self.offsets_enu_m.shape[1])

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(h, hdot, hddot)``, each ``(T, N, 3)``, at times ``t_s (T,)``; m, m/s, m/s^2."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        kt = self.keyframe_times_s
        off = self.offsets_enu_m
        if len(kt) == 1:
            h = np.broadcast_to(off[0], (len(t),) + off[0].shape).copy()
            hd = np.zeros_like(h)
            hdd = np.zeros_like(h)
        else:
            # segment k runs from keyframe k to k+1; clip to the first/last segment
            k = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, len(kt) - 2)
            t0 = kt[k] + self.hold_s[k]
            span = kt[k + 1] - t0
            s, ds, dds = min_jerk((t - t0) / span)
            delta = off[k + 1] - off[k]  # (T, N, 3)
            h = off[k] + s[:, None, None] * delta
            hd = (ds / span)[:, None, None] * delta
            hdd = (dds / span**2)[:, None, None] * delta
        for m in self.motions:
            a, b, c = m.sample(t)
            h = h + a
            hd = hd + b
            hdd = hdd + c
        return h, hd, hdd

    def h(self, t_s: float) -> np.ndarray:
        """Offsets ``(N, 3)`` at time ``t_s``, m."""
        out: np.ndarray = self.sample(np.array([t_s]))[0][0]
        return out

    def hdot(self, t_s: float) -> np.ndarray:
        """Offset rates ``(N, 3)`` at time ``t_s``, m/s."""
        out: np.ndarray = self.sample(np.array([t_s]))[1][0]
        return out

    def hddot(self, t_s: float) -> np.ndarray:
        """Offset accelerations ``(N, 3)`` at time ``t_s``, m/s^2."""
        out: np.ndarray = self.sample(np.array([t_s]))[2][0]
        return out

    def state(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(h, hdot, hddot)`` at one time, each ``(N, 3)``: one evaluation for all three."""
        h, hd, hdd = self.sample(np.array([t_s]))
        return h[0], hd[0], hdd[0]


@dataclass(frozen=True)
class Lights:
    """LED colour keyframes: the one definition of every drone's colour at every time.

    ``rgb(t)`` is a pure function of ``t`` (float64 arithmetic, rounded once to bytes), so
    simulate, render and fly, which all call it, show the same bytes at the same times.

    Attributes
    ----------
    times_s
        ``(K,)`` times at which each colour is reached, s.
    fade_s
        ``(K,)`` duration of the linear fade that ends at each keyframe, s (0: a step).
    rgb_keys
        ``(K, N, 3)`` colours 0..255 (gradients and content colours are resolved into these).
    blink_period_s
        ``(K,)`` blink period from each key until the next, s (0: steady); None: no blinks.
    blink_on_s
        ``(K,)`` how long the LEDs are on in each blink period (off: black), s.
    """

    times_s: np.ndarray
    fade_s: np.ndarray
    rgb_keys: np.ndarray
    blink_period_s: np.ndarray | None = None
    blink_on_s: np.ndarray | None = None

    def rgb(self, t_s: float) -> np.ndarray:
        """``(N, 3)`` uint8 colours at time ``t_s`` (s): before the first key its colour; a fade
        blends linearly into the next key over its ``fade_s``; a blink is on for ``blink_on_s``
        at the start of each ``blink_period_s`` counted from its key, black for the rest."""
        kt = self.times_s
        k = int(np.searchsorted(kt, t_s, side="right")) - 1
        if k < 0:
            first: np.ndarray = self.rgb_keys[0].astype(np.uint8)
            return first
        cur = self.rgb_keys[k].astype(float)
        if k + 1 < len(kt) and self.fade_s[k + 1] > 0:
            start = kt[k + 1] - self.fade_s[k + 1]
            if t_s > start:
                w = (t_s - start) / self.fade_s[k + 1]
                cur = (1.0 - w) * cur + w * self.rgb_keys[k + 1]
        out: np.ndarray = np.clip(np.rint(cur), 0, 255).astype(np.uint8)
        if self.blink_period_s is not None and self.blink_on_s is not None:
            period = float(self.blink_period_s[k])
            if period > 0:
                # the phase in whole periods, floored with a tolerance so that an edge at
                # k * period (not a binary fraction, e.g. 0.4 s) falls on the side the edges say
                phase = (t_s - float(kt[k])) / period
                if (phase - math.floor(phase + 1e-9)) * period >= self.blink_on_s[k] - 1e-9:
                    out[:] = 0
        return out
