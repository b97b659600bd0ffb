"""The paper's ablation laws (docs/controller.md 2.4) and the CTPD baseline, on the Controller interface
of controllers.py: same observer, prediction and feed-forward as NDO-BGFTSMC (fair ablations)."""

from __future__ import annotations

from ndoarm.control.base import ArmState, Controller, RefSample
from ndoarm.control.gains import ControllerConfig
from ndoarm.control.model import ArmParams, Terms, Vec3, mass_times
from ndoarm.control.reaching import hybrid
from ndoarm.control.surfaces import linear, nftsm
from ndoarm.control.switching import sgn


class NdoLsmc(Controller):
    """Ablation: linear SMC with the NDO and a sgn reaching law (controller.md 2.4)."""

    name = "ndo-lsmc"
    sgn_reaching = True

    def __init__(
        self, cfg: ControllerConfig, nominal: ArmParams, reply_lsb: tuple[Vec3, Vec3] | None = None
    ) -> None:
        super().__init__(cfg, nominal, reply_lsb)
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
    sgn_reaching = True

    def __init__(
        self, cfg: ControllerConfig, nominal: ArmParams, reply_lsb: tuple[Vec3, Vec3] | None = None
    ) -> None:
        super().__init__(cfg, nominal, reply_lsb)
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
    with_observer = False

    def __init__(
        self, cfg: ControllerConfig, nominal: ArmParams, reply_lsb: tuple[Vec3, Vec3] | None = None
    ) -> None:
        super().__init__(cfg, nominal, reply_lsb)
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
