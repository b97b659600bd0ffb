"""The discrete controller's common part (docs/controller.md 8d-8j): one interface for NDO-BGFTSMC and
its ablations (controllers.py, ablations.py).

Every controller has
- ``law(state, ref, dhat) -> tau``: the pure torque law, used inside the offline simulator's ODE;
- ``step(state, ref) -> tau``: one sample at ``rate_hz``: the reply kept in its quantization cell (8h),
  D_hat, the one-sample-old reply predicted to the command instant (8g), the law, the feed-forwards (8i,
  8m), the notch (8o), ``torque_limit``; the torque sent feeds the observer and the contact detector (8j);
- ``reset(state)``: forget the observer state (D_hat = 0 at the given state);
- ``observer``: the paper's NDO or the momentum observer (8f), or None (BGFTSMC, CTPD);
- ``last_s`` / ``last_dhat``: the sliding variable and the estimate of the last step (telemetry).
All of it is float arithmetic on 3-tuples (1000 calls a second; a numpy call costs about a step).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple

from ndoarm.control.adapt import Adaptation, CoulombAdapter, take_adaptation
from ndoarm.control.backlash import BacklashComp
from ndoarm.control.contact import Contact, ContactDetector
from ndoarm.control.feedback import friction_model, in_cells, predict, predict_pair
from ndoarm.control.gains import ControllerConfig
from ndoarm.control.model import (
    ArmParams,
    Terms,
    Vec3,
    consts,
    coriolis_times,
    mass_times,
    terms,
    terms_cqd,
)
from ndoarm.control.momentum import MomentumObserver
from ndoarm.control.notch import Notch
from ndoarm.control.observer import NDO
from ndoarm.control.payload import PayloadEstimator, take_payload
from ndoarm.control.ripple import RippleLearner

_ZERO: Vec3 = (0.0, 0.0, 0.0)
_new_state = tuple.__new__  # ArmState(...) without its generated __new__ (twice a step)
_tanh = math.tanh


def _scale(k: float, a: Vec3) -> Vec3:
    return (k * a[0], k * a[1], k * a[2])


def _add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


class ArmState(NamedTuple):
    q: Vec3
    qd: Vec3


class RefSample(NamedTuple):
    q: Vec3
    qd: Vec3
    qdd: Vec3


class Controller(ABC):
    name: str = ""

    with_observer: bool = True
    sgn_reaching: bool = False  # the reaching law has sgn(s) (discontinuous at s = 0): offline stepping

    def __init__(
        self, cfg: ControllerConfig, nominal: ArmParams, reply_lsb: tuple[Vec3, Vec3] | None = None
    ) -> None:
        self.cfg = cfg
        self.nominal = nominal
        pl = cfg.payload  # eq. 8q: a payload declared (start_kg), and estimated on line (estimate)
        self.k = consts(replace(nominal, payload_mass=nominal.payload_mass + pl.start_kg))
        self.payload = PayloadEstimator(pl, nominal, cfg.period) if pl.estimate else None
        self.dt = cfg.period
        self.tau_limit = cfg.torque_limit
        ob = cfg.observer
        self.observer: NDO | MomentumObserver | None = None
        if self.with_observer:
            self.observer = (
                MomentumObserver(cfg.observer_bandwidth, cfg.period, ob.second_stage)
                if ob.kind == "momentum"
                else NDO(ob.gain, ob.structure)
            )
        r = cfg.reaching
        self._mu1, self._mu2, self._k1, self._k2, self._z = r.mu1, r.mu2, r.k1, r.k2, r.z
        self.feedback_delay = ob.feedback_delay
        self.predicts = cfg.delay_compensation and ob.feedback_delay == 1  # eq. 8g
        # eq. 8h: the half-widths of the replies' quantization cells (position, velocity), or None
        self.qcell: Vec3 | None = None
        self.cell: Vec3 | None = None
        if reply_lsb is not None and ob.position_cell > 0.0:
            self.qcell = _scale(ob.position_cell, reply_lsb[0])
        if reply_lsb is not None and ob.velocity_cell > 0.0:
            self.cell = _scale(ob.velocity_cell, reply_lsb[1])
        self._pos_k = ob.position_gain / cfg.period if self.qcell is not None else 0.0  # eq. 8l
        # the prior's D_hat filter (8h, 5.5): its gain per sample per joint (1, D_hat itself, where
        # prior_bandwidth is 0), or None where it is 0 on every joint
        g = tuple(1.0 - math.exp(-w * cfg.period) if w else 1.0 for w in ob.prior_bandwidth)
        self._prior_g: Vec3 | None = (g[0], g[1], g[2]) if any(ob.prior_bandwidth) else None
        f = cfg.friction_ff
        self.ff = f if f.active else None  # eq. 8i
        adapts = self.ff is not None and f.adapt > 0.0 and self.observer is not None
        self.adapter = CoulombAdapter(f, cfg.period, cfg.observer_bandwidth) if adapts else None  # 8k
        self.contact = ContactDetector(cfg.contact, f.coulomb, cfg.period) if cfg.contact.enabled else None
        self.ripple: RippleLearner | None = None  # eq. 8m
        if cfg.ripple_ff.enabled and self.observer is not None:
            if not isinstance(self.observer, MomentumObserver):
                raise ValueError("controller.ripple_ff learns from the momentum observer (8m): kind momentum")
            self.ripple = RippleLearner(cfg.ripple_ff, cfg.period)
        bl = cfg.backlash  # eq. 8p
        self.backlash = BacklashComp(bl.play, bl.torque_band, self.dt) if any(bl.play) else None
        n = cfg.notch  # eq. 8o
        self.notch = Notch(n.frequency_hz, n.q, cfg.period) if any(n.frequency_hz) else None
        self.reset()

    def reset(self, state: ArmState | None = None) -> None:
        if self.observer is not None:
            self.observer.reset(state.qd if state is not None else _ZERO)
        if self.contact is not None:
            self.contact.reset()
        if self.adapter is not None:
            self.adapter.reset()  # what it learned stays
        if self.ripple is not None:
            self.ripple.reset()  # and here too
        for part in (self.payload, self.backlash):  # (the model keeps its payload: 8q)
            if part is not None:
                part.reset()
        self.last_adaptations: list[Adaptation] = []
        self._qlast: Vec3 | None = None  # the last step's q (the ripple's interval midpoint, 8m)
        # u: the torques the observer and the prediction are fed (what was sent, minus the feed-forward)
        self._tau1 = self._tau2 = _ZERO  # u of the previous step, and of the one before
        self._prior: Vec3 | None = None  # the model's velocity for the next reply (8h)
        self._qprior: Vec3 | None = None  # and its position
        self._dprior: Vec3 | None = None  # the filtered D_hat the prior is made with (prior_bandwidth)
        self.last_s = _ZERO
        self.last_dhat = _ZERO  # the estimate of D (eq. 3), feed-forward included
        self.last_qd: Vec3 = _ZERO  # the velocity estimate (8h)
        self.last_contact: Contact | None = None
        if self.notch is not None:
            self.notch.reset(_ZERO)

    def skip(self, ref: RefSample) -> None:
        """A cycle without a step: its replies were not all fresh and zero torque was sent. The next reply
        is then two periods after the last one the observer closed an interval on; it starts a new
        interval instead (D_hat kept), the quantization prior is carried on to the next reply, and the
        torque history records the zero that was sent (u = 0 - F_hat, 8i)."""
        obs = self.observer
        dhat = _ZERO
        if obs is not None:
            dhat = obs.estimate(self.last_qd)
            obs.primed = False
        f = self.ff
        ff = _ZERO if f is None else friction_model(f.coulomb, f.viscous, f.band, ref.qd)
        if self.ripple is not None and self._qlast is not None:  # 8m: the zero sent carried no r_hat
            ff = _add(ff, _scale(-1.0, self.ripple.torque(self._qlast)))
        u0 = (-ff[0], -ff[1], -ff[2])
        if self._prior is not None and self._qprior is not None:
            # the prior was for the reply skipped; carry it on to the next one (8g) under the torque
            # that acted in between (the one this controller last computed, or the zero of a gap)
            acting = self._tau1 if self.feedback_delay else u0
            q, qd = self._qprior, self._prior
            t = terms(self.k, q[1], q[2])
            dp = self._dprior or dhat
            self._qprior, self._prior = predict(t, coriolis_times(t, qd, qd), q, qd, acting, dp, self.dt)
        self._tau2 = self._tau1
        self._tau1 = u0
        if self.notch is not None:
            self.notch.reset(_ZERO)  # the zero was sent: the filter starts again from it (8o)

    def predicted(self, state: ArmState, fresh: Sequence[bool], age: int) -> ArmState | None:
        """Eq. 8n: each missing joint's reply replaced by the model's prediction of it (8g's prior), or
        None (zero torque) past ``predict_missing`` cycles of ``age`` or without a prior."""
        qp, vp = self._qprior, self._prior
        if qp is None or vp is None or age > self.cfg.predict_missing:
            return None
        q, qd = state
        return ArmState(
            (q[0] if fresh[0] else qp[0], q[1] if fresh[1] else qp[1], q[2] if fresh[2] else qp[2]),
            (qd[0] if fresh[0] else vp[0], qd[1] if fresh[1] else vp[1], qd[2] if fresh[2] else vp[2]),
        )

    def carry_from(self, old: Controller) -> None:
        """Take over the sample history of the controller this one replaces (a bumpless gains change)."""
        self._tau1, self._tau2, self._prior, self._qprior = old._tau1, old._tau2, old._prior, old._qprior
        self.last_dhat, self.last_s = old.last_dhat, old.last_s
        if self.notch is not None and old.notch is not None and self.notch.c == old.notch.c:
            self.notch.s1, self.notch.s2 = list(old.notch.s1), list(old.notch.s2)  # 8o: the same filter
        if self.payload is not None and old.payload is not None:
            self.carry_payload(old)
        if self.ripple is not None and old.ripple is not None:
            self.ripple.carry_from(old.ripple)  # 8m
            self._qlast = old._qlast
        if self.adapter and old.adapter and self.cfg.friction_ff == old.cfg.friction_ff and self.ff:
            self.adapter.coulomb = list(old.adapter.coulomb)  # the same friction, as learned (8k)
            self.ff = replace(self.ff, coulomb=tuple(old.adapter.coulomb))

    def carry_payload(self, old: Controller) -> None:
        """The payload as the old controller estimated it, into this one's model (8q)."""
        p, o = self.payload, old.payload
        assert p is not None and o is not None
        p.m, p.delta, p.p, p.wait, p.n = o.m, o.delta, o.p, o.wait, o.n
        self.k = consts(p.model())

    def saturate(self, tau: Vec3) -> Vec3:
        """Each joint's torque within +-torque_limit: min(max(tau, -lim), lim), as conditionals."""
        l0, l1, l2 = self.tau_limit
        t0, t1, t2 = tau
        t0 = -l0 if -l0 > t0 else t0
        t1 = -l1 if -l1 > t1 else t1
        t2 = -l2 if -l2 > t2 else t2
        return (l0 if l0 < t0 else t0, l1 if l1 < t1 else t1, l2 if l2 < t2 else t2)

    def step(self, state: ArmState, ref: RefSample) -> Vec3:
        """One sample: the reply (one sample old when feedback_delay = 1) -> the torque to send now.
        (The small vector helpers written out on locals: this is the daemon's 1 kHz call.)"""
        q, qd = state
        if self._prior is not None:  # eqs. 8h, 8l
            q, qd = in_cells(q, qd, self._qprior, self._prior, self.qcell, self.cell, self._pos_k)
        t, cqd = terms_cqd(self.k, q[1], q[2], qd)
        obs = self.observer
        tau1 = self._tau1
        if obs is not None:
            # The interval the observer closes now (previous sample -> this one) was driven by the
            # torque sent ``feedback_delay`` steps before the previous one: an MIT-mode reply carries
            # the state at the command's arrival, so feedback is one sample old (8e).
            rl = self.ripple
            before = obs.estimate(qd) if rl is not None else _ZERO
            obs.update(t, cqd, qd, self._tau2 if self.feedback_delay else tau1, self.dt)
            dhat = obs.estimate(qd)
            if rl is not None:  # eq. 8m: the interval's D_bar less D_hat, at its midpoint angle
                p, db = self._qlast, obs.dbar
                if p is not None and db is not None:  # (none when the interval was not closed: a skip)
                    mid = (0.5 * (p[0] + q[0]), 0.5 * (p[1] + q[1]), 0.5 * (p[2] + q[2]))
                    rl.learn(mid, qd, (db[0] - before[0], db[1] - before[1], db[2] - before[2]))
                self._qlast = q
        else:
            dhat = _ZERO
        self.last_qd = qd
        # 5.5: the prior (8h) takes D_hat itself, or through a first-order filter (prior_bandwidth), so
        # the estimate inside a cell, which follows the prior, does not confirm the observer's own fast
        # error back to it
        g = self._prior_g
        if g:
            a = self._dprior or dhat
            dp = (
                a[0] + g[0] * (dhat[0] - a[0]),
                a[1] + g[1] * (dhat[1] - a[1]),
                a[2] + g[2] * (dhat[2] - a[2]),
            )
        else:
            dp = dhat
        self._dprior = dp
        if self.predicts:  # eq. 8g: the state at the instant this command starts to act
            if dp is dhat:
                qp, qdp = self._qprior, self._prior = predict(t, cqd, q, qd, tau1, dhat, self.dt)
            else:
                qp, qdp, self._qprior, self._prior = predict_pair(t, cqd, q, qd, tau1, dhat, dp, self.dt)
            t, cqd = terms_cqd(self.k, qp[1], qp[2], qdp)
            law_state = _new_state(ArmState, (qp, qdp))
        else:
            law_state = _new_state(ArmState, (q, qd))
        f = self.ff
        if f is None:
            ff0 = ff1 = ff2 = 0.0
        else:  # eq. 8i from the reference velocity: friction_model(...), written out
            fc, fv, band = f.coulomb, f.viscous, f.band
            r0, r1, r2 = ref.qd
            ff0 = fc[0] * _tanh(r0 / band) + fv[0] * r0
            ff1 = fc[1] * _tanh(r1 / band) + fv[1] * r1
            ff2 = fc[2] * _tanh(r2 / band) + fv[2] * r2
        fr0, fr1, fr2 = ff0, ff1, ff2  # the friction's part (the contact residual's, 8j)
        if self.ripple is not None:  # eq. 8m: minus the ripple the motors will add where the command
            h = 0.5 * self.dt  # acts: at the middle of the period it is held
            lq, lv = law_state
            r = self.ripple.torque((lq[0] + h * lv[0], lq[1] + h * lv[1], lq[2] + h * lv[2]))
            ff0, ff1, ff2 = ff0 - r[0], ff1 - r[1], ff2 - r[2]
        if self.backlash is not None:  # eq. 8p: the law is given the links' angles behind the rotors'
            law_state = _new_state(
                ArmState, (self.backlash.link(law_state[0], t, cqd, ref.qdd), law_state[1])
            )
        law = self._law(t, cqd, law_state, ref, dhat)
        t0, t1, t2 = law[0] + ff0, law[1] + ff1, law[2] + ff2
        if self.notch is not None:  # eq. 8o; then saturate(), written out
            t0, t1, t2 = self.notch((t0, t1, t2))
        l0, l1, l2 = self.tau_limit
        t0 = -l0 if -l0 > t0 else t0
        t1 = -l1 if -l1 > t1 else t1
        t2 = -l2 if -l2 > t2 else t2
        t0 = l0 if l0 < t0 else t0
        t1 = l1 if l1 < t1 else t1
        t2 = l2 if l2 < t2 else t2
        tau = (t0, t1, t2)
        u = (t0 - ff0, t1 - ff1, t2 - ff2)
        if (self.cell or self.qcell) and not self.predicts:  # the next reply's prior (8h)
            acting = u if self.feedback_delay == 0 else tau1
            self._qprior, self._prior = predict(t, cqd, q, qd, acting, dp, self.dt)
        self._tau2 = tau1
        self._tau1 = u
        d = (dhat[0] - fr0, dhat[1] - fr1, dhat[2] - fr2)  # D_hat less the friction feed-forward only
        self.last_dhat = d
        if self.contact is not None:  # eq. 8j
            fr = _ZERO if f is None else friction_model(f.coulomb, f.viscous, f.band, qd)
            self.last_contact = self.contact.update(_add(d, fr), qd, ref.qd)
            if self.last_contact is not None and self.ripple is not None:
                self.ripple.reset()  # a contact is no ripple: learning pauses (8m)
        if self.adapter is not None:  # eq. 8k
            if self.last_contact is not None:
                self.adapter.reset()  # a contact is not friction
            self.last_adaptations = self.adapter.update(ref.qd, qd, dhat)
            for ad in self.last_adaptations:
                take_adaptation(self, ad, ref.qd[ad.joint])
        if self.payload is not None:  # eq. 8q
            if self.last_contact is not None:  # a contact is not payload: nothing until the detector re-arms
                self.payload.reset(self.cfg.contact.arm_s, self.dt)
            old = self.payload.m
            settled = self.backlash is None or self.backlash.settled()  # no joint in its play (8p); D':
            if self.payload.update(q, qd, ref, dhat, settled) is not None:  # the friction ff cancels F
                take_payload(self, self.payload, old)
        return tau

    def law(self, state: ArmState, ref: RefSample, dhat: Vec3) -> Vec3:
        """The unsaturated torque law, pure apart from recording ``last_s``. Controllers without an
        observer ignore ``dhat``."""
        if self.observer is None:
            dhat = _ZERO
        t = terms(self.k, state.q[1], state.q[2])
        return self._law(t, coriolis_times(t, state.qd, state.qd), state, ref, dhat)

    @abstractmethod
    def _law(self, t: Terms, cqd: Vec3, state: ArmState, ref: RefSample, dhat: Vec3) -> Vec3: ...

    def _computed_torque(
        self, t: Terms, cqd: Vec3, a: list[float], s: list[float], sw: list[float], dhat: Vec3
    ) -> Vec3:
        """M0 a + C0 qd + G0 - D_hat + tau_sw, recording s (the ablations' common form, controller.md 2.4)."""
        m = mass_times(t, (a[0], a[1], a[2]))
        self.last_s = (s[0], s[1], s[2])
        return (
            m[0] + cqd[0] - dhat[0] + sw[0],
            m[1] + cqd[1] + t.G2 - dhat[1] + sw[1],
            m[2] + cqd[2] + t.G3 - dhat[2] + sw[2],
        )
