"""NDO-BGFTSMC (docs/controller.md section 1) and its ablation without the observer; the registry of every
controller (the other ablations and the baseline: ablations.py)."""

from __future__ import annotations

import math
from math import copysign

from ndoarm.control.ablations import Ctpd, NdoLsmc, NdoNftsmc
from ndoarm.control.base import ArmState, Controller, RefSample
from ndoarm.control.gains import ControllerConfig
from ndoarm.control.model import ArmParams, Terms, Vec3
from ndoarm.control.switching import ImpFal

__all__ = ["CONTROLLERS", "PAPER_COMPARISON", "ArmState", "Controller", "RefSample", "make_controller"]


class _Gftsmc(Controller):
    """Backstepping GFTSM: tau = tau_eq (eq. 25) + tau_sw* (eq. 29), eq. 30."""

    def __init__(
        self, cfg: ControllerConfig, nominal: ArmParams, reply_lsb: tuple[Vec3, Vec3] | None = None
    ) -> None:
        super().__init__(cfg, nominal, reply_lsb)
        g = cfg.gftsm
        self._alpha, self._beta, self._r, self._eps = g.alpha, g.beta, g.o / g.p, g.eps
        i = cfg.impfal
        self._impfal = ImpFal(i.b, i.c, i.d, i.f1, i.f2)
        # the law's constants, each the very subexpression gftsm / ImpFal / hybrid evaluate, so the
        # written-out law below gives their values bit for bit (tests/test_controllers.py)
        self._br = tuple(b * self._r for b in g.beta)  # beta r (eq. 22)
        self._fal = (i.c, i.d, i.f1, i.c ** (1.0 - i.b), i.b, i.f1 * i.d**i.b, i.f2)

    def _law(self, t: Terms, cqd: Vec3, state: ArmState, ref: RefSample, dhat: Vec3) -> Vec3:
        """eqs. 18, 21, 22 (``surfaces.gftsm``), 28 (``switching.ImpFal``), 29 (``reaching.hybrid``), 25
        and 30, written out per joint on locals (the daemon's 1 kHz call)."""
        q, qd = state
        qdes, qd_des, qdd_des = ref
        alpha, beta, r, eps, br = self._alpha, self._beta, self._r, self._eps, self._br
        rm1 = r - 1.0
        mu1, mu2, k1, k2, z = self._mu1, self._mu2, self._k1, self._k2, self._z
        fc, fd, f1, fcp, fb, f1db, f2 = self._fal
        m11, m22, m23, m33, d2, d3, hb, g2, g3 = t
        e_ = [0.0, 0.0, 0.0]
        s = [0.0, 0.0, 0.0]
        qd_r = [0.0, 0.0, 0.0]
        qdd_r = [0.0, 0.0, 0.0]
        sw = [0.0, 0.0, 0.0]
        for i in (0, 1, 2):
            e = q[i] - qdes[i]
            ed = qd[i] - qd_des[i]
            ae = abs(e)  # eqs. 18, 21, 22 (surfaces.gftsm)
            sig = copysign(ae**r, e) if ae > 0.0 else 0.0
            qd_r[i] = qd_des[i] - alpha[i] * e - beta[i] * sig
            si = ed + alpha[i] * e + beta[i] * sig
            aef = ae if ae > eps else eps
            qdd_r[i] = qdd_des[i] - alpha[i] * ed - br[i] * aef**rm1 * ed
            a = abs(si)  # eq. 28 (switching.ImpFal)
            if a <= fc:
                phi = f1 * si / fcp
            elif a <= fd:
                phi = copysign(f1 * a**fb, si)
            else:
                phi = copysign(f1db + f2 * (a - fd), si)
            sw[i] = -mu1 * k1[i] * si - k2[i] * (mu1 + mu2 * a**z) * phi  # eq. 29 (reaching.hybrid)
            s[i] = si
            e_[i] = e
        self.last_s = (s[0], s[1], s[2])
        v1, v2, v3 = qd
        w1, w2, w3 = qd_r
        # eq. 25: tau_eq = M0 qdd_r + C0 qd_r + G0 - e - D_hat ; eq. 30: tau = tau_eq + tau_sw*
        # (model.mass_times and model.coriolis_times written out)
        return (
            m11 * qdd_r[0]
            + (0.5 * (d2 * v2 + d3 * v3) * w1 + 0.5 * v1 * (d2 * w2 + d3 * w3))
            - e_[0]
            - dhat[0]
            + sw[0],
            (m22 * qdd_r[1] + m23 * qdd_r[2])
            + (-0.5 * d2 * v1 * w1 - hb * v3 * w2 - hb * (v2 + v3) * w3)
            + g2
            - e_[1]
            - dhat[1]
            + sw[1],
            (m23 * qdd_r[1] + m33 * qdd_r[2])
            + (-0.5 * d3 * v1 * w1 + hb * v2 * w2)
            + g3
            - e_[2]
            - dhat[2]
            + sw[2],
        )


class NdoBgftsmc(_Gftsmc):
    """The proposed controller: NDO (eq. 8) + backstepping GFTSM with hybrid reaching law and Imp-fal."""

    name = "ndo-bgftsmc"


class Bgftsmc(_Gftsmc):
    """Ablation: the same sliding-mode law with D_hat = 0 and no observer (controller.md 2.4)."""

    name = "bgftsmc"
    with_observer = False


CONTROLLERS: dict[str, type[Controller]] = {
    c.name: c for c in (NdoBgftsmc, Bgftsmc, NdoLsmc, NdoNftsmc, Ctpd)
}

# The paper's comparison (Table 3) and the order of its tables.
PAPER_COMPARISON = ("ndo-bgftsmc", "bgftsmc", "ndo-lsmc", "ndo-nftsmc")


def make_controller(
    cfg: ControllerConfig,
    arm: ArmParams,
    name: str | None = None,
    reply_lsb: tuple[Vec3, Vec3] | None = None,
) -> Controller:
    """Build the controller named by ``name`` (default: ``cfg.name``) on the nominal model
    M0 = hbar M of the true arm ``arm`` (eq. 2). ``reply_lsb``: the replies' (position, velocity)
    resolution per joint (rad, rad/s), for the quantization-cell estimate (8h); None turns it off."""
    key = name or cfg.name
    try:
        cls = CONTROLLERS[key]
    except KeyError:
        raise ValueError(f"unknown controller {key!r}; expected one of {', '.join(CONTROLLERS)}") from None
    if not all(math.isfinite(x) or x == math.inf for x in cfg.torque_limit):
        raise ValueError(f"torque_limit must be positive numbers or inf, got {cfg.torque_limit!r}")
    return cls(cfg, arm.scaled(cfg.hbar), reply_lsb)
