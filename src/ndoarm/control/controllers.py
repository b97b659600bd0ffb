"""NDO-BGFTSMC and its ablations behind one interface (docs/controller.md section 1 and 2.4).

Every controller has
- ``law(state, ref, dhat) -> tau``: the pure torque law, used inside the offline simulator's ODE;
- ``step(state, ref) -> tau``: one sample of the discrete controller the daemon runs at ``rate_hz``:
  estimate D_hat, compute the law, saturate to ``torque_limit``, feed the saturated torque to the
  observer (so the estimate stays consistent with what the motors were asked to do);
- ``reset(state)``: forget the observer state (D_hat = 0 at the given state);
- ``observer``: the NDO, or None (BGFTSMC, CTPD);
- ``last_s`` / ``last_dhat``: the sliding variable and the estimate of the last step (telemetry).

All of it is float arithmetic on 3-tuples: the daemon calls ``step`` 1000 times a second and a numpy
call costs about as much as a whole step here (bench/bench_controller.py).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

from ndoarm.control.gains import ControllerConfig
from ndoarm.control.model import ArmParams, Terms, Vec3, consts, coriolis_times, mass_times, terms
from ndoarm.control.observer import NDO
from ndoarm.control.reaching import hybrid
from ndoarm.control.surfaces import gftsm, linear, nftsm
from ndoarm.control.switching import ImpFal, sgn

_ZERO: Vec3 = (0.0, 0.0, 0.0)


class ArmState(NamedTuple):
    q: Vec3
    qd: Vec3


class RefSample(NamedTuple):
    q: Vec3
    qd: Vec3
    qdd: Vec3


class Controller(ABC):
    name: str = ""

    def __init__(self, cfg: ControllerConfig, nominal: ArmParams, with_observer: bool) -> None:
        self.cfg = cfg
        self.nominal = nominal
        self.k = consts(nominal)
        self.dt = cfg.period
        self.tau_limit = cfg.torque_limit
        self.observer: NDO | None = NDO(cfg.observer.gain, cfg.observer.structure) if with_observer else None
        r = cfg.reaching
        self._mu1, self._mu2, self._k1, self._k2, self._z = r.mu1, r.mu2, r.k1, r.k2, r.z
        self.feedback_delay = cfg.observer.feedback_delay
        self._tau1: Vec3 = _ZERO  # torque of the previous step
        self._tau2: Vec3 = _ZERO  # and of the one before
        self.last_s: Vec3 = _ZERO
        self.last_dhat: Vec3 = _ZERO

    def reset(self, state: ArmState | None = None) -> None:
        if self.observer is not None:
            self.observer.reset(state.qd if state is not None else _ZERO)
        self._tau1 = self._tau2 = _ZERO
        self.last_s = _ZERO
        self.last_dhat = _ZERO

    def saturate(self, tau: Vec3) -> Vec3:
        lim = self.tau_limit
        return (
            min(max(tau[0], -lim[0]), lim[0]),
            min(max(tau[1], -lim[1]), lim[1]),
            min(max(tau[2], -lim[2]), lim[2]),
        )

    def step(self, state: ArmState, ref: RefSample) -> Vec3:
        t = terms(self.k, state.q[1], state.q[2])
        qd = state.qd
        cqd = coriolis_times(t, qd, qd)
        obs = self.observer
        if obs is not None:
            # The interval the observer closes now (previous sample -> this one) was driven by the
            # torque sent ``feedback_delay`` steps before the previous one: an MIT-mode reply carries
            # the state at the command's arrival, so feedback is one sample old. Pairing the interval
            # with the wrong torque makes D_hat see its own torque changes and oscillate.
            obs.update(t, cqd, qd, self._tau2 if self.feedback_delay else self._tau1, self.dt)
            dhat = obs.estimate(qd)
        else:
            dhat = _ZERO
        tau = self.saturate(self._law(t, cqd, state, ref, dhat))
        self._tau2 = self._tau1
        self._tau1 = tau
        self.last_dhat = dhat
        return tau

    def continuous(self, state: ArmState, ref: RefSample, z: Vec3) -> tuple[Vec3, Vec3, Vec3]:
        """The continuous-time controller for an ODE right-hand side (offline ``continuous`` mode):
        given the observer state z, return (saturated tau, dZ/dt, D_hat). Same law as ``step``."""
        t = terms(self.k, state.q[1], state.q[2])
        qd = state.qd
        cqd = coriolis_times(t, qd, qd)
        obs = self.observer
        if obs is None:
            return self.saturate(self._law(t, cqd, state, ref, _ZERO)), _ZERO, _ZERO
        p = obs.p(qd)
        dhat = (z[0] + p[0], z[1] + p[1], z[2] + p[2])
        tau = self.saturate(self._law(t, cqd, state, ref, dhat))
        return tau, obs.derivative(t, cqd, qd, tau, z), dhat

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


class _Gftsmc(Controller):
    """Backstepping GFTSM: tau = tau_eq (eq. 25) + tau_sw* (eq. 29), eq. 30."""

    def __init__(self, cfg: ControllerConfig, nominal: ArmParams, with_observer: bool) -> None:
        super().__init__(cfg, nominal, with_observer)
        g = cfg.gftsm
        self._alpha, self._beta, self._r, self._eps = g.alpha, g.beta, g.o / g.p, g.eps
        i = cfg.impfal
        self._impfal = ImpFal(i.b, i.c, i.d, i.f1, i.f2)

    def _law(self, t: Terms, cqd: Vec3, state: ArmState, ref: RefSample, dhat: Vec3) -> Vec3:
        q, qd = state
        qdes, qd_des, qdd_des = ref
        alpha, beta, r, eps = self._alpha, self._beta, self._r, self._eps
        mu1, mu2, k1, k2, z = self._mu1, self._mu2, self._k1, self._k2, self._z
        f = self._impfal
        s = [0.0, 0.0, 0.0]
        qd_r = [0.0, 0.0, 0.0]
        qdd_r = [0.0, 0.0, 0.0]
        sw = [0.0, 0.0, 0.0]
        for i in range(3):
            si, qd_r[i], qdd_r[i] = gftsm(
                q[i] - qdes[i], qd[i] - qd_des[i], qd_des[i], qdd_des[i], alpha[i], beta[i], r, eps
            )  # eqs. 18, 21, 22
            s[i] = si
            sw[i] = hybrid(si, f(si), mu1, mu2, k1[i], k2[i], z)  # eq. 29 (with eq. 28)
        m = mass_times(t, (qdd_r[0], qdd_r[1], qdd_r[2]))
        c = coriolis_times(t, qd, (qd_r[0], qd_r[1], qd_r[2]))
        self.last_s = (s[0], s[1], s[2])
        # eq. 25: tau_eq = M0 qdd_r + C0 qd_r + G0 - e - D_hat ; eq. 30: tau = tau_eq + tau_sw*
        return (
            m[0] + c[0] - (q[0] - qdes[0]) - dhat[0] + sw[0],
            m[1] + c[1] + t.G2 - (q[1] - qdes[1]) - dhat[1] + sw[1],
            m[2] + c[2] + t.G3 - (q[2] - qdes[2]) - dhat[2] + sw[2],
        )


class NdoBgftsmc(_Gftsmc):
    """The proposed controller: NDO (eq. 8) + backstepping GFTSM with hybrid reaching law and Imp-fal."""

    name = "ndo-bgftsmc"

    def __init__(self, cfg: ControllerConfig, nominal: ArmParams) -> None:
        super().__init__(cfg, nominal, with_observer=True)


class Bgftsmc(_Gftsmc):
    """Ablation: the same sliding-mode law with D_hat = 0 and no observer (controller.md 2.4)."""

    name = "bgftsmc"

    def __init__(self, cfg: ControllerConfig, nominal: ArmParams) -> None:
        super().__init__(cfg, nominal, with_observer=False)


class NdoLsmc(Controller):
    """Ablation: linear SMC with the NDO and a sgn reaching law (controller.md 2.4)."""

    name = "ndo-lsmc"

    def __init__(self, cfg: ControllerConfig, nominal: ArmParams) -> None:
        super().__init__(cfg, nominal, with_observer=True)
        self._lam = cfg.lsmc.lam

    def _law(self, t: Terms, cqd: Vec3, state: ArmState, ref: RefSample, dhat: Vec3) -> Vec3:
        q, qd = state
        qdes, qd_des, qdd_des = ref
        lam = self._lam
        mu1, mu2, k1, k2, z = self._mu1, self._mu2, self._k1, self._k2, self._z
        a = [0.0, 0.0, 0.0]
        s = [0.0, 0.0, 0.0]
        sw = [0.0, 0.0, 0.0]
        for i in range(3):
            ed = qd[i] - qd_des[i]
            si = linear(q[i] - qdes[i], ed, lam[i])
            s[i] = si
            a[i] = qdd_des[i] - lam[i] * ed
            sw[i] = hybrid(si, sgn(si), mu1, mu2, k1[i], k2[i], z)
        return self._computed_torque(t, cqd, a, s, sw, dhat)


class NdoNftsmc(Controller):
    """Ablation: nonsingular fast terminal SMC with the NDO and a sgn reaching law (controller.md 2.4)."""

    name = "ndo-nftsmc"

    def __init__(self, cfg: ControllerConfig, nominal: ArmParams) -> None:
        super().__init__(cfg, nominal, with_observer=True)
        n = cfg.nftsmc
        self._alpha, self._beta, self._gamma, self._pq = n.alpha, n.beta, n.gamma, n.p / n.q

    def _law(self, t: Terms, cqd: Vec3, state: ArmState, ref: RefSample, dhat: Vec3) -> Vec3:
        q, qd = state
        qdes, qd_des, qdd_des = ref
        alpha, beta, gamma, pq = self._alpha, self._beta, self._gamma, self._pq
        mu1, mu2, k1, k2, z = self._mu1, self._mu2, self._k1, self._k2, self._z
        a = [0.0, 0.0, 0.0]
        s = [0.0, 0.0, 0.0]
        sw = [0.0, 0.0, 0.0]
        for i in range(3):
            si, corr = nftsm(q[i] - qdes[i], qd[i] - qd_des[i], alpha, beta, gamma, pq)
            s[i] = si
            a[i] = qdd_des[i] - corr
            sw[i] = hybrid(si, sgn(si), mu1, mu2, k1[i], k2[i], z)
        return self._computed_torque(t, cqd, a, s, sw, dhat)


class Ctpd(Controller):
    """Baseline: computed-torque PD on the nominal model, no observer, no sliding mode (CHOSEN gains)."""

    name = "ctpd"

    def __init__(self, cfg: ControllerConfig, nominal: ArmParams) -> None:
        super().__init__(cfg, nominal, with_observer=False)
        self._kp, self._kd = cfg.ctpd.kp, cfg.ctpd.kd

    def _law(self, t: Terms, cqd: Vec3, state: ArmState, ref: RefSample, dhat: Vec3) -> Vec3:
        q, qd = state
        qdes, qd_des, qdd_des = ref
        kp, kd = self._kp, self._kd
        a = [0.0, 0.0, 0.0]
        s = [0.0, 0.0, 0.0]
        for i in range(3):
            e = q[i] - qdes[i]
            ed = qd[i] - qd_des[i]
            s[i] = ed + (kp[i] / kd[i] if kd[i] > 0.0 else 0.0) * e  # reported only (telemetry)
            a[i] = qdd_des[i] - kd[i] * ed - kp[i] * e
        m = mass_times(t, (a[0], a[1], a[2]))
        self.last_s = (s[0], s[1], s[2])
        return (m[0] + cqd[0] - dhat[0], m[1] + cqd[1] + t.G2 - dhat[1], m[2] + cqd[2] + t.G3 - dhat[2])


CONTROLLERS: dict[str, type[Controller]] = {
    c.name: c for c in (NdoBgftsmc, Bgftsmc, NdoLsmc, NdoNftsmc, Ctpd)
}

# The paper's comparison (Table 3) and the order of its tables.
PAPER_COMPARISON = ("ndo-bgftsmc", "bgftsmc", "ndo-lsmc", "ndo-nftsmc")


def make_controller(cfg: ControllerConfig, arm: ArmParams, name: str | None = None) -> Controller:
    """Build the controller named by ``name`` (default: ``cfg.name``) on the nominal model
    M0 = hbar M of the true arm ``arm`` (eq. 2)."""
    key = name or cfg.name
    try:
        cls = CONTROLLERS[key]
    except KeyError:
        raise ValueError(f"unknown controller {key!r}; expected one of {', '.join(CONTROLLERS)}") from None
    if not all(math.isfinite(x) or x == math.inf for x in cfg.torque_limit):
        raise ValueError(f"torque_limit must be positive numbers or inf, got {cfg.torque_limit!r}")
    return cls(cfg, arm.scaled(cfg.hbar))
