"""Coulomb adaptation at velocity reversals (docs/controller.md 8k), beyond the paper. Pure.

The observer fed u = tau - F_hat(qd_d) (8i) estimates D' = F_hat - F + tau_ext + model error. Across a
reversal of the reference the Coulomb terms of F_hat and of the true friction F both flip, and nothing
else that D' holds moves much in the ~0.1 s it takes: an external torque and the model error at the
(nearly still) configuration cancel in the difference. With D'_b taken as |qd_d| falls below
``adapt_speed`` and D'_a once the reference has reversed and the estimated velocity is AFTER times that
speed the new way:

  D'_a - D'_b = (F_hat_c - F_c) (s_a - s_b) = 2 s_a (F_hat_c - F_c)
  F_hat_c <- F_hat_c - kappa s_a (D'_a - D'_b) / 2                         (8k)

kept within [ADAPT_MIN, ADAPT_MAX] x the configured coefficient. D'_a is taken once the observer has
settled after the joint first moved AFTER x that speed the new way: when D' changed by less than
SETTLE_SHARE of the configured F_c over one of the observer's time constants (1 / w). A joint whose
static friction is above Coulomb (2.3b) breaks away at F_s, and the observer's
D' holds that peak for a few of its time constants; read at the break-away it learns the stiction as
Coulomb friction (F_c taken 18 % high on paper-sim's yaw at F_s = 1.5 F_c). kappa = ``adapt`` (1: the whole
mismatch at once). The caller moves the observer's estimate with the feed-forward, by the change of
F_hat at the present velocity, so the sum tau = law - D' + F_hat does not jump (bumpless). The viscous
coefficient is not adapted: its error is a smooth disturbance the observer follows.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, NamedTuple

from ndoarm.control.gains import FrictionFfConfig
from ndoarm.control.model import Vec3, bump
from ndoarm.control.switching import sgn  # every call has a nonzero argument (the speed checks)

ADAPT_MIN = 0.5  # CHOSEN: the adapted Coulomb coefficient stays within these multiples of the
ADAPT_MAX = 2.0  # configured (identified) one: a mis-adaptation cannot remove or triple the feed-forward
WINDOW_S = 1.0  # CHOSEN: a reversal whose samples are further apart than this is not used
AFTER = 4.0  # CHOSEN: D'_a once the joint moves the new way at AFTER x adapt_speed: past sticking, where
# the contact detector's threshold is no longer widened (8j), so a contact made at the reversal is
# reported (and the adaptation dropped) before it could be learned as friction
SETTLE_SHARE = 0.02  # CHOSEN: D' settled when it moved less than this share of F_c in one time constant
# 1 / w (a first-order response then has less than about 3 % of F_c left to go)


class Adaptation(NamedTuple):
    joint: int
    jump: float  # N m, D'_a - D'_b
    old: float  # N m, the Coulomb coefficient before
    new: float  # and after


class CoulombAdapter:
    def __init__(self, cfg: FrictionFfConfig, period: float, bandwidth: Vec3 = (1e9, 1e9, 1e9)) -> None:
        """``bandwidth``: the observer's per joint (rad/s): D'_a waits for it to settle (SETTLE_SHARE)."""
        self.cfg = cfg
        self.kappa = cfg.adapt
        self.speed = cfg.adapt_speed
        self._window_n = round(WINDOW_S / period)
        self._tc_n = [max(1, round(1.0 / (w * period))) for w in bandwidth]  # one time constant, cycles
        self._still = [SETTLE_SHARE * c for c in cfg.coulomb]
        self.coulomb = list(cfg.coulomb)
        self.count = 0  # adaptations made
        self.reset()

    def reset(self) -> None:
        """Forget a reversal in progress (enable, a reported contact); keep what was learned."""
        # 0: moving; 1: the reference slowing towards a reversal; 2: the reference reversed (a joint held
        # or blocked does not follow and tells nothing: the window runs out); 3: the joint moves the new
        # way, the observer settling (SETTLE)
        self._phase = [0, 0, 0]
        self._recent: list[list[float]] = [[], [], []]  # phase 3: D' of the last time constant
        self._before = [0.0, 0.0, 0.0]
        self._sign = [0.0, 0.0, 0.0]
        self._n = [0, 0, 0]  # cycles since D'_b

    def update(self, qd_ref: Vec3, qd: Vec3, dprime: Vec3) -> list[Adaptation]:
        """One cycle: the reference and estimated velocity and the observer's D'. Returns the
        adaptations made this cycle (none, usually)."""
        v0 = self.speed
        ph = self._phase
        if not (ph[0] or ph[1] or ph[2]):  # the usual cycle: no reversal in progress, and none starts
            a0, a1, a2 = abs(qd_ref[0]), abs(qd_ref[1]), abs(qd_ref[2])
            if not (0.0 < a0 < v0 or 0.0 < a1 < v0 or 0.0 < a2 < v0):
                return []
        out: list[Adaptation] = []
        for i in range(3):
            v = qd_ref[i]
            phase = self._phase[i]
            if phase == 0:
                if 0.0 < abs(v) < v0:  # slowing down: D'_b
                    self._phase[i], self._before[i], self._sign[i], self._n[i] = 1, dprime[i], sgn(v), 0
                continue
            self._n[i] += 1
            if self._n[i] > self._window_n:
                self._phase[i] = 0  # stopped, or slow for too long: not a reversal
            elif phase == 1 and abs(v) >= v0:
                if sgn(v) == self._sign[i]:
                    self._phase[i] = 0  # sped up again the same way
                else:
                    self._phase[i], self._sign[i] = 2, sgn(v)
            elif phase == 2 and qd[i] * self._sign[i] >= AFTER * v0:
                self._phase[i] = 3  # it moves clearly the new way: D'_a once D' has settled
                self._recent[i] = [dprime[i]]
            elif phase == 3:
                if qd[i] * self._sign[i] < v0:
                    self._phase[i] = 0  # it slowed again before the observer settled: not used
                    continue
                h = self._recent[i]
                h.append(dprime[i])
                if len(h) > self._tc_n[i]:
                    if abs(h[-1] - h[0]) <= self._still[i]:
                        self._phase[i] = 0  # D'_a
                        out.append(self._adapt(i, dprime[i]))
                    del h[0]
        return out

    def _adapt(self, i: int, d: float) -> Adaptation:
        s = self._sign[i]
        jump = d - self._before[i]
        old = self.coulomb[i]
        c = self.cfg.coulomb[i]
        new = min(max(old - self.kappa * s * jump / 2.0, ADAPT_MIN * c), ADAPT_MAX * c)
        self.coulomb[i] = new
        self.count += 1
        return Adaptation(i, jump, old, new)


def take_adaptation(c: Any, a: Adaptation, v: float) -> None:
    """Take an adapted Coulomb coefficient (8k) bumplessly: the observer's D' and the torque history
    u = tau - F_hat move by the feed-forward's change at the present velocity v."""
    f = c.ff
    assert f is not None and c.observer is not None
    c.ff = replace(f, coulomb=bump(f.coulomb, a.joint, a.new - a.old))
    d = (a.new - a.old) * math.tanh(v / f.band)
    c.observer.shift(a.joint, d)
    c._tau1, c._tau2 = bump(c._tau1, a.joint, -d), bump(c._tau2, a.joint, -d)


def friction_summary(c: Any) -> dict[str, object]:
    """The feed-forward's Coulomb coefficients as they stand (8i, 8k) and the adaptations made."""
    return {
        "coulomb": None if c.ff is None else list(c.ff.coulomb),
        "adaptations": 0 if c.adapter is None else c.adapter.count,
    }
