"""NDO-BGFTSMC (docs/controller.md section 1) and its ablation without the observer; the registry of every
controller (the other ablations and the baseline: ablations.py)."""

from __future__ import annotations

import math

from ndoarm.control.ablations import Ctpd, NdoLsmc, NdoNftsmc
from ndoarm.control.base import ArmState, Controller, RefSample
from ndoarm.control.gains import ControllerConfig
from ndoarm.control.model import ArmParams, Terms, Vec3, coriolis_times, mass_times
from ndoarm.control.reaching import hybrid
from ndoarm.control.surfaces import gftsm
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
