"""Eq. 8q of docs/controller.md: the payload estimated on line and put into the model (gain scheduling on
the payload). Pure.

A tip payload m_p enters M, C and G linearly (model.consts: a, b, c, g2, g3 each gain a multiple of m_p),
so the rigid-body torque is tau_0(m) = tau_0(0) + Y(q, qd, qdd) m with Y = dM/dm qdd + dC/dm qd + dG/dm,
the same closed forms on the consts' derivative (``unit``). The model's payload m_hat short of the
true one by delta leaves D = -Y delta in the disturbance (eq. 3, the friction apart), so the observer's
estimate gives the regression

  -D_hat' = Y(q, qd, qdd_d) delta + noise      (D_hat' of D' = F_hat - F + ...: the friction feed-forward
                                                 cancels the friction, 8i; qdd_d the reference's)

A scalar recursive least squares estimates delta, with forgetting over ``forget_s``, updated only while
|Y| is at least ``min_excitation`` (N m/kg: the pose and motion tell a payload), each joint's equation
only while that joint slips (STICK_SPEED), only while the arm tracks (TRACK_ERROR), and not for WARM_S
after a reset (an enable) or until a reported contact's detector has re-armed. Its variance is kept
within ``p0``, and a non-finite estimate is reset. A steady external torque along gravity that lasts
for seconds is indistinguishable from a payload and is learned as one, within ``max_kg``: the contact
detector (8j) is what tells a push. Every ``apply_s`` the
estimate goes into the model: m_hat += delta_hat within [0, ``max_kg``] (the arm's rating) and at most
``max_rate`` kg/s, delta_hat -> 0. The observer's estimate moves by +Y Delta at that sample, so that the
law's torque does not jump (bumpless), and the observer takes that sample again on the new model
(``rebase``: its next interval closes on one model). A reported contact resets the estimate: a
contact is not payload.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from ndoarm.control.model import ArmParams, Consts, Vec3, consts, coriolis_times, mass_times, terms
from ndoarm.control.options import PayloadConfig

WARM_S = 0.25  # CHOSEN: nothing learned this long after a reset (the observer converging: 50 of its
# time constants at the default bandwidth)
STICK_SPEED = 0.05  # rad/s, CHOSEN: a joint's equation is used only while it slips faster than this
TRACK_ERROR = 0.01  # rad, CHOSEN: a sample is used only while every joint tracks within this


def unit(nominal: ArmParams) -> Consts:
    """d consts / d m_p: the payload's part of each constant per kg (model.consts)."""
    one, none = consts(replace(nominal, payload_mass=1.0)), consts(replace(nominal, payload_mass=0.0))
    return Consts(*(a - b for a, b in zip(one, none, strict=True)))


def regressor(u: Consts, q: Vec3, qd: Vec3, qdd: Vec3) -> Vec3:
    """Y(q, qd, qdd): d(M qdd + C qd + G) / d m_p (the closed forms are linear in the consts)."""
    t = terms(u, q[1], q[2])
    m = mass_times(t, qdd)
    c = coriolis_times(t, qd, qd)
    return (m[0] + c[0], m[1] + c[1] + t.G2, m[2] + c[2] + t.G3)


class PayloadEstimator:
    def __init__(self, cfg: PayloadConfig, nominal: ArmParams, period: float) -> None:
        self.cfg = cfg
        self.base = nominal  # the model without the estimate
        self.u = unit(nominal)
        self.m = cfg.start_kg  # the model's payload now
        self.delta = 0.0  # the estimate of what the model still lacks
        self.p = cfg.p0
        self.lam = math.exp(-period / cfg.forget_s)
        self.every = max(1, round(cfg.apply_s / period))
        self.step_max = cfg.max_rate * self.every * period  # kg per application: max_rate
        self.warm = round(WARM_S / period)
        self.wait = self.warm
        self.n = 0
        self.last_y: Vec3 = (0.0, 0.0, 0.0)
        self.last_state: tuple[Vec3, Vec3] = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def model(self) -> ArmParams:
        """The nominal model with the payload as estimated."""
        return replace(self.base, payload_mass=self.base.payload_mass + self.m)

    def reset(self, hold_s: float = WARM_S, period: float | None = None) -> None:
        """A new start (an enable), or a contact reported: the running estimate goes and nothing is learned
        for ``hold_s`` (the observer converging; a contact's detector re-arming); what the model holds
        stays (``ndoctl status`` shows it)."""
        self.delta, self.p = 0.0, self.cfg.p0
        self.wait = self.warm if period is None else max(self.warm, round(hold_s / period))

    def update(self, q: Vec3, qd: Vec3, ref: Any, dhat: Vec3, settled: bool = True) -> float | None:
        """One sample (``ref``: the RefSample; D_hat'). Returns the model's new payload when it is to
        change now (the caller rebuilds the model), else None. A joint's equation is used only while it
        and its reference slip faster than STICK_SPEED (near rest the observer holds the stuck friction,
        not a payload); a sample only while every joint tracks within TRACK_ERROR (not a transient) and
        ``settled``: no joint in its play (8p: the teeth's crossing is not a payload)."""
        y = regressor(self.u, q, qd, ref.qdd)
        self.last_y, self.last_state = y, (q, qd)  # (the sample the observer took this step)
        if self.wait:
            self.wait -= 1
        elif settled and all(abs(a - b) <= TRACK_ERROR for a, b in zip(q, ref.q, strict=True)):
            w = [abs(qd[j]) >= STICK_SPEED and abs(ref.qd[j]) >= STICK_SPEED for j in (0, 1, 2)]
            yy = sum(y[j] * y[j] for j in (0, 1, 2) if w[j])
            if yy >= self.cfg.min_excitation**2:
                e = sum((-dhat[j] - y[j] * self.delta) * y[j] for j in (0, 1, 2) if w[j])
                g = self.p / (self.lam + self.p * yy)  # scalar RLS on -D_hat = Y delta
                self.delta += g * e
                self.p = min(self.cfg.p0, (self.p - g * yy * self.p) / self.lam)  # no windup past p0
                if not (math.isfinite(self.delta) and math.isfinite(self.p)):
                    self.reset()  # a non-finite D_hat or state never reaches the model
        self.n += 1
        if self.n % self.every:
            return None
        d = max(-self.step_max, min(self.step_max, self.delta))
        new = max(0.0, min(self.cfg.max_kg, self.m + d))
        if new == self.m:
            return None
        self.delta -= new - self.m
        self.m = new
        return new


def take_payload(c: Any, est: PayloadEstimator, old: float) -> None:
    """The model takes the new payload estimate bumplessly (8q): its constants, and the observer's D_hat
    moved by +Y (m_new - m_old) at the last sample, whose terms the observer takes again on the new
    model (``rebase``: its next interval closes on one model, and is not skipped: a restart at every
    application set off excursions with backlash)."""
    c.k = consts(est.model())
    y, d = est.last_y, est.m - old
    obs = c.observer
    if obs is not None:
        for j in (0, 1, 2):
            obs.shift(j, y[j] * d)
        q, qd = est.last_state
        t = terms(c.k, q[1], q[2])
        obs.rebase(t, coriolis_times(t, qd, qd), qd)


def payload_summary(c: Any) -> dict[str, object]:
    """The payload the model holds (declared, or as estimated: 8q), for the daemon's status."""
    est = c.payload
    declared = c.cfg.payload.start_kg
    return {"model_kg": declared if est is None else est.m, "estimating": est is not None}
