"""The motors' torque ripple learned on line and fed forward (docs/controller.md 8m), beyond the paper.
Pure.

A motor adds a position-dependent ripple r_j(q_j) to its command (cogging and torque ripple, 2.3c), at
n_j periods per joint revolution (the pole pairs times the gear ratio for the fundamental). Its
estimate r_hat_j = a_j sin(n_j q_j) + b_j cos(n_j q_j) is subtracted from the command, and the observer
is fed the command without it, so that the observer's disturbance holds what is left, r - r_hat. The
momentum observer's raw interval estimate D_bar (8f, before its filter: no lag but a half sample),
less the D_hat it had before the interval (what the observer has not taken up: a steady disturbance
drops out, the ripple beyond its bandwidth stays), drives an LMS at the interval's midpoint angle:

  a_j <- a_j + gain T (D_bar_j - D_hat_j) sin(n_j q_mid,j),  b_j <- ... cos(n_j q_mid,j)         (8m)

A joint learns only while its ripple passes at ``min_rate_hz`` or faster (slower, a steady disturbance
would be taken for it), not in the first WARM_S after a reset (an enable, a reported contact), and
never from a non-finite D_bar. The learned amplitude is kept within ``max_amplitude``.
"""

from __future__ import annotations

import math

from ndoarm.control.model import Vec3
from ndoarm.control.options import RippleFfConfig

_sin = math.sin
_cos = math.cos
_TWO_PI = 2.0 * math.pi
WARM_S = 0.5  # CHOSEN: no learning this long after a reset (the observer converging, the start-up's errors)


class RippleLearner:
    __slots__ = ("a", "b", "g", "n", "top", "v_min", "wait", "warm")

    def __init__(self, cfg: RippleFfConfig, period: float) -> None:
        self.n = cfg.cycles
        self.top = cfg.max_amplitude
        self.g = cfg.gain * period
        # the ripple passes at n |qd| / 2 pi Hz: at least min_rate_hz from this speed on
        self.v_min = tuple(_TWO_PI * cfg.min_rate_hz / n if n > 0.0 else math.inf for n in cfg.cycles)
        self.a = list(cfg.start_sin)  # from `ndoctl identify ripple`, or zero
        self.b = list(cfg.start_cos)
        self.warm = round(WARM_S / period)  # cycles after a reset before learning (the observer converging)
        self.wait = self.warm

    def reset(self) -> None:
        """A new start (enable), or a contact reported: what was learned stays (unless not finite); the
        observer converges again first."""
        self.wait = self.warm
        for j in (0, 1, 2):
            if not (math.isfinite(self.a[j]) and math.isfinite(self.b[j])):
                self.a[j] = self.b[j] = 0.0

    def carry_from(self, old: RippleLearner) -> None:
        """A gains change with the same periods: the ripple as learned goes on (bumpless)."""
        if old.n == self.n:
            self.a, self.b, self.wait = list(old.a), list(old.b), old.wait

    def torque(self, q: Vec3) -> Vec3:
        """r_hat(q): the ripple the motors will add at q (8m)."""
        n, a, b = self.n, self.a, self.b
        x0, x1, x2 = n[0] * q[0], n[1] * q[1], n[2] * q[2]
        return (
            a[0] * _sin(x0) + b[0] * _cos(x0),
            a[1] * _sin(x1) + b[1] * _cos(x1),
            a[2] * _sin(x2) + b[2] * _cos(x2),
        )

    def learn(self, q_mid: Vec3, qd: Vec3, dbar: Vec3) -> None:
        """One interval's D_bar (less the observer's D_hat before it: what the observer has not taken
        up, 8m) at its midpoint angle; a joint slower than v_min learns nothing."""
        if self.wait:
            self.wait -= 1
            return
        n, g, a, b, v = self.n, self.g, self.a, self.b, self.v_min
        for j in (0, 1, 2):
            if abs(qd[j]) >= v[j] and math.isfinite(dbar[j]):
                x = n[j] * q_mid[j]
                e = g * dbar[j]
                a[j] += e * _sin(x)
                b[j] += e * _cos(x)
                h = math.hypot(a[j], b[j])
                if h > self.top[j]:  # bounded: a learned ripple no larger than max_amplitude
                    a[j] *= self.top[j] / h
                    b[j] *= self.top[j] / h

    def amplitude(self) -> Vec3:
        """The learned ripple's amplitude per joint (N m)."""
        a, b = self.a, self.b
        return (math.hypot(a[0], b[0]), math.hypot(a[1], b[1]), math.hypot(a[2], b[2]))
