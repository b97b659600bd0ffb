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
        and 30, written out per joint on locals (the daemon's 1 kHz call; each joint's block is the same
        text with its own index: e error, ed its rate, s the surface, w = qd_r, a = qdd_r, sw tau_sw*)."""
        (q0, q1, q2), (v0, v1, v2) = state
        (qdes0, qdes1, qdes2), (qv0, qv1, qv2), (qa0, qa1, qa2) = ref
        al0, al1, al2 = self._alpha
        be0, be1, be2 = self._beta
        br0, br1, br2 = self._br
        r, eps = self._r, self._eps
        rm1 = r - 1.0
        mu1, mu2, z = self._mu1, self._mu2, self._z
        k1_0, k1_1, k1_2 = self._k1
        k2_0, k2_1, k2_2 = self._k2
        fc, fd, f1, fcp, fb, f1db, f2 = self._fal
        m11, m22, m23, m33, d2, d3, hb, g2, g3 = t
        e0 = q0 - qdes0
        ed0 = v0 - qv0
        ae = e0 if e0 >= 0.0 else -e0
        sig = copysign(ae**r, e0) if ae > 0.0 else 0.0
        w0 = qv0 - al0 * e0 - be0 * sig
        s0 = ed0 + al0 * e0 + be0 * sig
        aef = ae if ae > eps else eps
        a0 = qa0 - al0 * ed0 - br0 * aef**rm1 * ed0
        a = s0 if s0 >= 0.0 else -s0
        if a <= fc:
            phi = f1 * s0 / fcp
        elif a <= fd:
            phi = copysign(f1 * a**fb, s0)
        else:
            phi = copysign(f1db + f2 * (a - fd), s0)
        sw0 = -mu1 * k1_0 * s0 - k2_0 * (mu1 + mu2 * a**z) * phi
        e1 = q1 - qdes1
        ed1 = v1 - qv1
        ae = e1 if e1 >= 0.0 else -e1
        sig = copysign(ae**r, e1) if ae > 0.0 else 0.0
        w1 = qv1 - al1 * e1 - be1 * sig
        s1 = ed1 + al1 * e1 + be1 * sig
        aef = ae if ae > eps else eps
        a1 = qa1 - al1 * ed1 - br1 * aef**rm1 * ed1
        a = s1 if s1 >= 0.0 else -s1
        if a <= fc:
            phi = f1 * s1 / fcp
        elif a <= fd:
            phi = copysign(f1 * a**fb, s1)
        else:
            phi = copysign(f1db + f2 * (a - fd), s1)
        sw1 = -mu1 * k1_1 * s1 - k2_1 * (mu1 + mu2 * a**z) * phi
        e2 = q2 - qdes2
        ed2 = v2 - qv2
        ae = e2 if e2 >= 0.0 else -e2
        sig = copysign(ae**r, e2) if ae > 0.0 else 0.0
        w2 = qv2 - al2 * e2 - be2 * sig
        s2 = ed2 + al2 * e2 + be2 * sig
        aef = ae if ae > eps else eps
        a2 = qa2 - al2 * ed2 - br2 * aef**rm1 * ed2
        a = s2 if s2 >= 0.0 else -s2
        if a <= fc:
            phi = f1 * s2 / fcp
        elif a <= fd:
            phi = copysign(f1 * a**fb, s2)
        else:
            phi = copysign(f1db + f2 * (a - fd), s2)
        sw2 = -mu1 * k1_2 * s2 - k2_2 * (mu1 + mu2 * a**z) * phi

        self.last_s = (s0, s1, s2)
        # eq. 25: tau_eq = M0 qdd_r + C0 qd_r + G0 - e - D_hat ; eq. 30: tau = tau_eq + tau_sw*
        # (model.mass_times and model.coriolis_times written out)
        return (
            m11 * a0 + (0.5 * (d2 * v1 + d3 * v2) * w0 + 0.5 * v0 * (d2 * w1 + d3 * w2)) - e0 - dhat[0] + sw0,
            (m22 * a1 + m23 * a2)
            + (-0.5 * d2 * v0 * w0 - hb * v2 * w1 - hb * (v1 + v2) * w2)
            + g2
            - e1
            - dhat[1]
            + sw1,
            (m23 * a1 + m33 * a2) + (-0.5 * d3 * v0 * w0 + hb * v1 * w1) + g3 - e2 - dhat[2] + sw2,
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
