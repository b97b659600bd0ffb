"""The ``controller`` config section: law, gains and observer, as frozen dataclasses (each gain's source:
FOUND in the paper, or CHOSEN, with docs/controller.md's section); each key within its bound, whose table
is control/bounds.py (docs/controller.md, "Gain bounds")."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ndoarm.config import ConfigError, check_keys, choice, flag, number, section, vec3
from ndoarm.control.bounds import BOUNDS, TORQUE_BOUNDS, check_torque
from ndoarm.control.model import Vec3

# --- controller ---------------------------------------------------------------------------------------

CONTROLLER_NAMES = ("ndo-bgftsmc", "bgftsmc", "ndo-lsmc", "ndo-nftsmc", "ctpd")
OBSERVER_STRUCTURES = ("lower-triangular", "diagonal")
OBSERVER_KINDS = ("paper", "momentum")
CONTACT_REACTIONS = ("fault", "stop")


@dataclass(frozen=True, slots=True)
class ObserverConfig:
    gain: float = 456.0  # FOUND (paper text): p = 456 L qd
    structure: str = "lower-triangular"  # FOUND: unit lower-triangular L; "diagonal" is the CHOSEN option
    # CHOSEN: samples between a torque command and the feedback that first shows its effect; 1 for
    # MIT-mode motors, which reply to each command with the state at its arrival.
    feedback_delay: int = 1
    # "paper": eqs. 5-8 with D_NL = gain L M0^-1 (8d). "momentum" (CHOSEN, docs/controller.md 8f): the
    # generalized-momentum form with a constant per-joint bandwidth, D_NL = diag(bandwidth).
    kind: str = "paper"
    bandwidth: Vec3 | None = None  # rad/s; None: CHOSEN from the rate, rate_hz / 5 (w T = 0.2)
    second_stage: bool = True  # CHOSEN: a second first-order stage at the same bandwidth (8f)
    # CHOSEN: half-width, in reply LSBs, of the velocity cell the estimate is kept in (8h); 0 = off
    velocity_cell: float = 0.5
    position_cell: float = 0.5  # CHOSEN: the same for the position (8h); 0 = off
    # rad/s per joint: the prior (8h) takes D_hat through a first-order filter this wide; 0 = D_hat
    # itself (5.5)
    prior_bandwidth: Vec3 = (0.0, 0.0, 0.0)
    # CHOSEN (8l): the share of the position clamp's correction, per sample, that also corrects the
    # velocity prior (needs position_cell); 0 = off
    position_gain: float = 0.0


@dataclass(frozen=True, slots=True)
class FrictionFfConfig:  # eq. 8i; coefficients identified (ndoctl identify friction) or CHOSEN
    coulomb: Vec3 = (0.0, 0.0, 0.0)  # N m
    viscous: Vec3 = (0.0, 0.0, 0.0)  # N m s/rad
    band: float = 0.01  # rad/s, CHOSEN: the tanh width of the Coulomb term's sign
    adapt: float = 0.0  # eq. 8k: the share of the Coulomb mismatch corrected at a reversal; 0: off
    adapt_speed: float = 0.05  # rad/s, CHOSEN: D' is compared below and above this reference speed

    @property
    def active(self) -> bool:
        return any(self.coulomb) or any(self.viscous)


@dataclass(frozen=True, slots=True)
class ContactConfig:  # eq. 8j, CHOSEN
    enabled: bool = False
    threshold: Vec3 = (1.0, 1.0, 1.0)  # N m of external-torque residual beyond its baseline
    cycles: int = 3  # consecutive cycles beyond the threshold
    baseline_s: float = 0.25  # time constant of the residual's level-and-trend baseline
    reaction: str = "fault"  # "fault": zero torque; "stop": hold the measured pose
    arm_s: float = 1.0  # the baseline is learned this long after a reset before a contact may be reported
    stick_band: float = 0.1  # rad/s: below it the threshold widens towards 2 F_c more (sticking)
    noise_k: float = 5.0  # the threshold is at least this many rms of the residual's own deviation
    noise_s: float = 5.0  # s, the time constant of that rms


@dataclass(frozen=True, slots=True)
class GftsmConfig:  # eq. 21; all CHOSEN (controller.md 2.6)
    alpha: Vec3 = (7.0, 7.0, 7.0)
    beta: Vec3 = (2.0, 2.0, 2.0)
    p: float = 9.0
    o: float = 5.0
    eps: float = 1e-3  # decision 3: floor on |e| in |e|^(o/p - 1)


@dataclass(frozen=True, slots=True)
class ReachingConfig:  # eqs. 26-27, 29; all CHOSEN
    mu1: float = 0.5
    mu2: float = 0.5
    k1: Vec3 = (30.0, 30.0, 30.0)
    k2: Vec3 = (80.0, 60.0, 40.0)
    z: float = 0.5


@dataclass(frozen=True, slots=True)
class ImpfalConfig:  # eq. 28; all CHOSEN
    b: float = 0.5
    c: float = 0.02
    d: float = 1.0
    f1: float = 1.0
    f2: float = 1.0


@dataclass(frozen=True, slots=True)
class LsmcConfig:  # controller.md 2.4; L FOUND
    lam: Vec3 = (5.0, 5.0, 5.0)


@dataclass(frozen=True, slots=True)
class NftsmcConfig:  # controller.md 2.4; FOUND values, CHOSEN coefficient convention
    alpha: float = 7.0
    beta: float = 2.0
    gamma: float = 2.0
    p: float = 9.0
    q: float = 5.0  # |e_dot|^(2 - p/q) has a positive exponent: no singular term to floor


@dataclass(frozen=True, slots=True)
class CtpdConfig:  # CHOSEN baseline: critically damped at 20 rad/s
    kp: Vec3 = (400.0, 400.0, 400.0)
    kd: Vec3 = (40.0, 40.0, 40.0)


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    name: str = "ndo-bgftsmc"
    rate_hz: float = 1000.0
    hbar: float = 0.98  # FOUND: M0 = hbar M
    torque_limit: Vec3 = (math.inf, math.inf, math.inf)  # the controller's own saturation (N*m)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    gftsm: GftsmConfig = field(default_factory=GftsmConfig)
    reaching: ReachingConfig = field(default_factory=ReachingConfig)
    impfal: ImpfalConfig = field(default_factory=ImpfalConfig)
    lsmc: LsmcConfig = field(default_factory=LsmcConfig)
    nftsmc: NftsmcConfig = field(default_factory=NftsmcConfig)
    ctpd: CtpdConfig = field(default_factory=CtpdConfig)
    # CHOSEN (8g): predict the one-sample-old reply to the command instant; acts when feedback_delay = 1
    delay_compensation: bool = True
    friction_ff: FrictionFfConfig = field(default_factory=FrictionFfConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def observer_bandwidth(self) -> Vec3:
        """The momentum observer's per-joint bandwidth (rad/s): configured, or rate_hz / 5 (CHOSEN)."""
        w = self.observer.bandwidth
        if w is None:
            return (self.rate_hz / 5.0,) * 3
        return w


def parse_controller(d: Any, path: str = "controller", hbar: float = 0.98) -> ControllerConfig:
    """The section, each key within its bound (control/bounds.py: ``BOUNDS`` as it is read, then
    ``TORQUE_BOUNDS`` against the section's own torque limit); ConfigError naming the key otherwise."""
    d = section(d, path, required=False)
    check_keys(d, path, {"name", "rate_hz", "torque_limit", "observer", "gftsm", "reaching", "impfal", "lsmc",
                         "nftsmc", "ctpd", "delay_compensation", "friction_ff", "contact"})  # fmt: skip
    df = ControllerConfig()
    rate = number(d, "rate_hz", path, df.rate_hz, **BOUNDS["rate_hz"].kw(1.0))

    def sub(name: str, keys: set[str]) -> tuple[dict[str, Any], str]:
        sp = f"{path}.{name}"
        sd = section(d.get(name), sp, required=False)
        check_keys(sd, sp, keys)
        return sd, sp

    def num(sd: dict[str, Any], name: str, key: str, default: float) -> float:
        return number(sd, key, f"{path}.{name}", default, **BOUNDS[f"{name}.{key}"].kw(rate))

    def v3(sd: dict[str, Any], name: str, key: str, default: Vec3) -> Vec3:
        return vec3(sd, key, f"{path}.{name}", default, **BOUNDS[f"{name}.{key}"].kw(rate))

    ob_keys = {"gain", "structure", "feedback_delay", "kind", "bandwidth", "second_stage", "velocity_cell",
               "prior_bandwidth", "position_cell", "position_gain"}  # fmt: skip
    ob, po = sub("observer", ob_keys)
    dob = df.observer
    fd = ob.get("feedback_delay", dob.feedback_delay)
    if fd not in (0, 1) or isinstance(fd, bool):
        raise ConfigError(f"{po}.feedback_delay", f"expected 0 or 1 (samples), got {fd!r}")
    observer = ObserverConfig(
        gain=num(ob, "observer", "gain", dob.gain),
        structure=choice(ob, "structure", po, OBSERVER_STRUCTURES, dob.structure),
        feedback_delay=int(fd),
        kind=choice(ob, "kind", po, OBSERVER_KINDS, dob.kind),
        bandwidth=None if ob.get("bandwidth") is None else v3(ob, "observer", "bandwidth", (0.0,) * 3),
        second_stage=flag(ob, "second_stage", po, dob.second_stage),
        velocity_cell=num(ob, "observer", "velocity_cell", dob.velocity_cell),
        position_cell=num(ob, "observer", "position_cell", dob.position_cell),
        prior_bandwidth=v3(ob, "observer", "prior_bandwidth", dob.prior_bandwidth),
        position_gain=num(ob, "observer", "position_gain", dob.position_gain),
    )
    if observer.position_gain > 0.0 and observer.position_cell == 0.0:
        raise ConfigError(
            f"{po}.position_gain", "corrects the velocity by the position cell: needs position_cell > 0"
        )

    g, pg = sub("gftsm", {"alpha", "beta", "p", "o", "eps"})
    dg = df.gftsm
    gftsm = GftsmConfig(
        alpha=v3(g, "gftsm", "alpha", dg.alpha),
        beta=v3(g, "gftsm", "beta", dg.beta),
        p=num(g, "gftsm", "p", dg.p),
        o=num(g, "gftsm", "o", dg.o),
        eps=num(g, "gftsm", "eps", dg.eps),
    )
    if not gftsm.p > gftsm.o:
        raise ConfigError(f"{pg}.o", f"expected o < p (p/o > 1, eq. 21), got o={gftsm.o:g}, p={gftsm.p:g}")

    r, _ = sub("reaching", {"mu1", "mu2", "k1", "k2", "z"})
    dr = df.reaching
    reaching = ReachingConfig(
        mu1=num(r, "reaching", "mu1", dr.mu1),
        mu2=num(r, "reaching", "mu2", dr.mu2),
        k1=v3(r, "reaching", "k1", dr.k1),
        k2=v3(r, "reaching", "k2", dr.k2),
        z=num(r, "reaching", "z", dr.z),
    )

    im, pi = sub("impfal", {"b", "c", "d", "f1", "f2"})
    di = df.impfal
    impfal = ImpfalConfig(*(num(im, "impfal", k, getattr(di, k)) for k in ("b", "c", "d", "f1", "f2")))
    if not impfal.d > impfal.c:
        raise ConfigError(f"{pi}.d", f"expected d > c (eq. 28 zones), got c={impfal.c:g}, d={impfal.d:g}")

    ls, _ = sub("lsmc", {"lam"})
    lsmc = LsmcConfig(lam=v3(ls, "lsmc", "lam", df.lsmc.lam))

    nf, pn = sub("nftsmc", {"alpha", "beta", "gamma", "p", "q"})
    dn = df.nftsmc
    nftsmc = NftsmcConfig(
        *(num(nf, "nftsmc", k, getattr(dn, k)) for k in ("alpha", "beta", "gamma", "p", "q"))
    )
    ratio = nftsmc.p / nftsmc.q
    if not 1.0 < ratio < 2.0:
        raise ConfigError(f"{pn}.p", f"expected 1 < p/q < 2 (NFTSM), got p/q = {ratio:g}")
    if not nftsmc.gamma > ratio:
        raise ConfigError(f"{pn}.gamma", f"expected gamma > p/q = {ratio:g}, got {nftsmc.gamma:g}")

    ct, _ = sub("ctpd", {"kp", "kd"})
    ctpd = CtpdConfig(kp=v3(ct, "ctpd", "kp", df.ctpd.kp), kd=v3(ct, "ctpd", "kd", df.ctpd.kd))

    ff, _ = sub("friction_ff", {"coulomb", "viscous", "band", "adapt", "adapt_speed"})
    dff = df.friction_ff
    friction_ff = FrictionFfConfig(
        coulomb=v3(ff, "friction_ff", "coulomb", dff.coulomb),
        viscous=v3(ff, "friction_ff", "viscous", dff.viscous),
        band=num(ff, "friction_ff", "band", dff.band),
        adapt=num(ff, "friction_ff", "adapt", dff.adapt),
        adapt_speed=num(ff, "friction_ff", "adapt_speed", dff.adapt_speed),
    )

    co_keys = {"enabled", "threshold", "cycles", "baseline_s", "reaction", "arm_s", "stick_band", "noise_k",
               "noise_s"}  # fmt: skip
    co, pk = sub("contact", co_keys)
    dc = df.contact
    cycles = co.get("cycles", dc.cycles)
    cb = BOUNDS["contact.cycles"]
    if isinstance(cycles, bool) or not isinstance(cycles, int) or not cb.lo <= cycles <= cb.hi:  # type: ignore[operator]
        raise ConfigError(f"{pk}.cycles", f"expected a whole number of cycles in 1..1000, got {cycles!r}")
    contact = ContactConfig(
        enabled=flag(co, "enabled", pk, dc.enabled),
        threshold=v3(co, "contact", "threshold", dc.threshold),
        cycles=cycles,
        baseline_s=num(co, "contact", "baseline_s", dc.baseline_s),
        reaction=choice(co, "reaction", pk, CONTACT_REACTIONS, dc.reaction),
        arm_s=num(co, "contact", "arm_s", dc.arm_s),
        stick_band=num(co, "contact", "stick_band", dc.stick_band),
        noise_k=num(co, "contact", "noise_k", dc.noise_k),
        noise_s=num(co, "contact", "noise_s", dc.noise_s),
    )

    out = ControllerConfig(
        name=choice(d, "name", path, CONTROLLER_NAMES, df.name),
        rate_hz=rate,
        hbar=hbar,
        torque_limit=vec3(
            d, "torque_limit", path, df.torque_limit, allow_inf=True, **BOUNDS["torque_limit"].kw(rate)
        ),
        observer=observer,
        gftsm=gftsm,
        reaching=reaching,
        impfal=impfal,
        lsmc=lsmc,
        nftsmc=nftsmc,
        ctpd=ctpd,
        delay_compensation=flag(d, "delay_compensation", path, df.delay_compensation),
        friction_ff=friction_ff,
        contact=contact,
    )
    check_torque(out, out.torque_limit, path)
    return out


__all__ = ["BOUNDS", "TORQUE_BOUNDS", "ControllerConfig", "parse_controller"]
