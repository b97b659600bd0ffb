"""Contact detection from the disturbance estimate (docs/controller.md 8j), beyond the paper. Pure.

The external-torque residual is r = D_hat + F_hat(qd): the estimate of the lumped disturbance of eq. 3
(D = -friction + model error + external torque) with the identified friction at the estimated velocity
added back. What is left is the external torque plus the model error at the state, which changes slowly
with the configuration; a level-and-trend baseline b follows it (time constant ``baseline_s``) and a
contact is |r - b| beyond the joint's threshold for ``cycles`` consecutive cycles. Near zero velocity the
Coulomb term is unknown within +-F_c (sticking, and the observer re-converging after the flip), so the
threshold widens there by 2 F_c (1 - tanh(v / stick_band)), v the smaller of |qd| and |qd_ref|.
The baseline stops following while the residual is beyond the threshold,
so a contact is not learned as model error, and while the joint is near sticking (the threshold widened
to more than twice its value) for at most FREEZE_S, so a contact made at a reversal is found once the
joint moves again.
After a reset (enable, a reported contact) the detector learns
its baseline for ``arm_s`` before it may report: the observer converges and the baseline settles.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ndoarm.control.gains import ContactConfig
from ndoarm.control.model import Vec3

FREEZE_S = 0.3  # CHOSEN: the baseline is held near sticking at most this long (a reversal's dwell is
# shorter); a joint at rest for longer (HOLD) learns again


class Contact(NamedTuple):
    joint: int
    residual: float  # N m, r - baseline
    threshold: float  # N m, as widened at this velocity


class ContactDetector:
    def __init__(self, cfg: ContactConfig, coulomb: Vec3, period: float) -> None:
        self.cfg = cfg
        self.coulomb = coulomb
        self.band = cfg.stick_band
        self.T = period
        g = min(1.0, period / cfg.baseline_s)
        self._alpha = 1.0 - (1.0 - g) ** 2  # critically damped double exponential smoothing (Brown)
        self._beta = g * g
        self._arm_n = max(1, round(cfg.arm_s / period))
        self._freeze_n = round(FREEZE_S / period)
        self.reset()

    def reset(self) -> None:
        self.level: list[float] | None = None
        self.trend = [0.0, 0.0, 0.0]
        self.count = [0, 0, 0]
        self.stuck = [0, 0, 0]  # cycles the baseline has been held near sticking
        self.last: Vec3 = (0.0, 0.0, 0.0)  # r - baseline, telemetry
        self.k = 0

    def update(self, r: Vec3, qd: Vec3, qd_ref: Vec3) -> Contact | None:
        """One cycle: the residual r, the estimated and the reference velocity (the slower of the two
        says how close the joint is to sticking); a Contact once a joint has been beyond
        its threshold for ``cycles`` cycles (then the detector starts over), else None."""
        if self.level is None:
            self.level = [r[0], r[1], r[2]]
        self.k += 1
        armed = self.k > self._arm_n
        cfg, T = self.cfg, self.T
        level, trend, count = self.level, self.trend, self.count
        out = [0.0, 0.0, 0.0]
        hit: Contact | None = None
        for i in range(3):
            pred = level[i] + trend[i] * T
            dev = r[i] - pred
            out[i] = dev
            v = min(abs(qd[i]), abs(qd_ref[i]))
            thr = cfg.threshold[i] + 2.0 * self.coulomb[i] * (1.0 - math.tanh(v / self.band))
            if armed and abs(dev) > thr:
                count[i] += 1
                level[i] = pred  # frozen: a contact is not model error
                if count[i] >= cfg.cycles and hit is None:
                    hit = Contact(i, dev, thr)
            elif thr > 2.0 * cfg.threshold[i] and self.stuck[i] < self._freeze_n:
                count[i] = 0
                self.stuck[i] += 1
                level[i] = pred  # near sticking: not learned either, so a contact then is found after
            else:
                if thr <= 2.0 * cfg.threshold[i]:
                    self.stuck[i] = 0
                count[i] = 0
                level[i] = pred + self._alpha * dev
                trend[i] += self._beta * dev / T
        self.last = (out[0], out[1], out[2])
        if hit is not None:
            self.reset()
        return hit
