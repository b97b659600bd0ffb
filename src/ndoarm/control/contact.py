"""Contact detection from the disturbance estimate (docs/controller.md 8j), beyond the paper. Pure.

The external-torque residual is r = D_hat + F_hat(qd): the estimate of the lumped disturbance of eq. 3
(D = -friction + model error + external torque) with the identified friction at the estimated velocity
added back. What is left is the external torque plus the model error at the state, which changes slowly
with the configuration; a level-and-trend baseline b follows it (time constant ``baseline_s``) and a
contact is |r - b| beyond the joint's threshold for ``cycles`` consecutive cycles. Near zero velocity the
Coulomb term is unknown within +-F_c (sticking, and the observer re-converging after the flip), so the
threshold widens there by 2 F_c (1 - tanh(v / stick_band)), v the smaller of |qd| and |qd_ref|.
The baseline stops following while the residual is beyond the threshold,
so a contact is not learned as model error, and while the joint is near sticking (the widening more than
the configured threshold) for at most FREEZE_S, so a contact made at a reversal is found once the
joint moves again; a joint at rest for longer (HOLD) learns again (the observer converges after an
enable, a payload changes the model error). A level learned at rest takes in the stuck friction, though
(anywhere within +-F_c), which is gone the moment the joint breaks away while the widening has gone
within ~0.1 rad/s: the threshold widens instead by max(widening, doubt). The doubt is F_c times what the
level can have taken of a step in m cycles at rest, 1 - (1 - g)^m (1 - m g / (1 - g)) (at most 1.14; all
of F_c for a level started at rest), and decays by (1 - g)^n (1 + n g / (1 - g)) over the n cycles
learned while moving since: the envelope of the smoother's step response (g = T / ``baseline_s``; the
critically damped smoother's double root is 1 - g). At rest the widening (2 F_c) already covers it.
The threshold is also never below ``noise_k`` times the rms of the deviation r - b itself, learned
(time constant ``noise_s``) where the threshold is not widened, from half-way through the arming time
(the approach from the start pose is not noise), the doubt's learning-away included (learning only
the part beyond the doubt let the 0.3 kg payload below through): a residual noisier than the
configured threshold assumed raises it instead of reporting its noise. An unknown tip
payload of 0.3 kg on the platform triples the shoulder's inertia and the estimate's error moves 0.1-0.2
N m at 2 Hz, twice the shoulder's threshold; on the unloaded arm the floor stays below the configured
thresholds. After a reset (enable, a reported contact) the detector learns its baseline for ``arm_s``
before it may report: the observer converges and the baseline settles.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from ndoarm.control.gains import ContactConfig
from ndoarm.control.model import Vec3

STEP_PEAK = 1.14  # the critically damped smoother's step response peaks at 1 + e^-2 (1.135)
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
        self._gl = g / (1.0 - g) if g < 1.0 else 0.0
        self._lam = 1.0 - g
        self._gv = min(1.0, period / cfg.noise_s)
        self._arm_n = max(1, round(cfg.arm_s / period))
        self._freeze_n = round(FREEZE_S / period)
        self.reset()

    def reset(self) -> None:
        self.level: list[float] | None = None
        self.trend = [0.0, 0.0, 0.0]
        self.unsure = [0.0, 0.0, 0.0]  # N m: stuck friction the level may hold (<= 1.14 F_c); 0: none
        self.decay = [1.0, 1.0, 1.0]  # (1 - g)^n after n cycles learned while moving since
        self.learned = [0, 0, 0]  # n
        self.rest_decay = [1.0, 1.0, 1.0]  # (1 - g)^m after m cycles learned at rest
        self.count = [0, 0, 0]
        self.stuck = [0, 0, 0]  # cycles the baseline has been held near sticking
        self.var = [0.0, 0.0, 0.0]  # mean square of r - b where the threshold is not widened
        self.nvar = [0, 0, 0]  # the samples it has learned from (a plain mean until 1/n < T/noise_s)
        self.last: Vec3 = (0.0, 0.0, 0.0)  # r - baseline, telemetry
        self.k = 0

    def update(self, r: Vec3, qd: Vec3, qd_ref: Vec3) -> Contact | None:
        """One cycle: the residual r, the estimated and the reference velocity (the slower of the two
        says how close the joint is to sticking); a Contact once a joint has been beyond
        its threshold for ``cycles`` cycles (then the detector starts over), else None."""
        started = self.level is None
        if started:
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
            base = cfg.threshold[i]  # as configured; the noise floor below may raise it
            widen = 2.0 * self.coulomb[i] * (1.0 - math.tanh(v / self.band))
            if started and widen > base:
                self.unsure[i] = self.coulomb[i]  # a level started at rest: all of a stuck friction
            doubt = 0.0
            if self.unsure[i]:
                doubt = self.unsure[i] * self.decay[i] * (1.0 + self.learned[i] * self._gl)
            thr = max(base, cfg.noise_k * math.sqrt(self.var[i])) + max(widen, doubt)
            if armed and abs(dev) > thr:
                count[i] += 1
                level[i] = pred  # frozen: a contact is not model error
                if count[i] >= cfg.cycles and hit is None:
                    hit = Contact(i, dev, thr)
            elif widen > base and self.stuck[i] < self._freeze_n:
                count[i] = 0
                self.stuck[i] += 1
                level[i] = pred  # near sticking: not learned either, so a contact then is found after
            else:
                count[i] = 0
                level[i] = pred + self._alpha * dev
                trend[i] += self._beta * dev / T
                if widen > base:  # learned at rest: the level takes in the stuck friction, as a step
                    m = self.stuck[i] - self._freeze_n + 1  # cycles learned at rest so far
                    self.stuck[i] += 1
                    self.rest_decay[i] *= self._lam
                    took = min(STEP_PEAK, 1.0 - self.rest_decay[i] * (1.0 - m * self._gl))
                    self.unsure[i] = max(doubt, self.coulomb[i] * took)
                    self.decay[i], self.learned[i] = 1.0, 0
                    continue
                self.stuck[i] = 0
                self.rest_decay[i] = 1.0
                if doubt:
                    self.learned[i] += 1
                    self.decay[i] *= self._lam
                    if doubt < 1e-3 * base:
                        self.unsure[i] = 0.0  # learned away
                if widen < 0.1 * base and 2 * self.k > self._arm_n:
                    self._learn_noise(i, dev)
        self.last = (out[0], out[1], out[2])
        if hit is not None:
            self.reset()
        return hit

    def _learn_noise(self, i: int, dev: float) -> None:
        self.nvar[i] += 1
        g = max(self._gv, 1.0 / self.nvar[i])
        self.var[i] += g * (dev * dev - self.var[i])
