"""The ``controller`` config section: law, gains and observer, as frozen dataclasses (each gain's source:
FOUND in the paper, or CHOSEN, with docs/controller.md's section)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ndoarm.config import ConfigError, check_keys, choice, flag, number, section, vec3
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
    d = section(d, path, required=False)
    check_keys(
        d,
        path,
        {
            "name",
            "rate_hz",
            "torque_limit",
            "observer",
            "gftsm",
            "reaching",
            "impfal",
            "lsmc",
            "nftsmc",
            "ctpd",
            "delay_compensation",
            "friction_ff",
            "contact",
        },
    )
    df = ControllerConfig()

    ob = section(d.get("observer"), f"{path}.observer", required=False)
    check_keys(
        ob,
        f"{path}.observer",
        {
            "gain",
            "structure",
            "feedback_delay",
            "kind",
            "bandwidth",
            "second_stage",
            "velocity_cell",
            "prior_bandwidth",
            "position_cell",
            "position_gain",
        },
    )
    fd = ob.get("feedback_delay", df.observer.feedback_delay)
    if fd not in (0, 1) or isinstance(fd, bool):
        raise ConfigError(f"{path}.observer.feedback_delay", f"expected 0 or 1 (samples), got {fd!r}")
    observer = ObserverConfig(
        gain=number(ob, "gain", f"{path}.observer", df.observer.gain, lo=0.0, lo_open=True),
        structure=choice(ob, "structure", f"{path}.observer", OBSERVER_STRUCTURES, df.observer.structure),
        feedback_delay=int(fd),
        kind=choice(ob, "kind", f"{path}.observer", OBSERVER_KINDS, df.observer.kind),
        bandwidth=(
            None
            if ob.get("bandwidth") is None
            else vec3(ob, "bandwidth", f"{path}.observer", (0.0,) * 3, lo=0.0, lo_open=True)
        ),
        second_stage=flag(ob, "second_stage", f"{path}.observer", df.observer.second_stage),
        velocity_cell=number(
            ob, "velocity_cell", f"{path}.observer", df.observer.velocity_cell, lo=0.0, hi=4.0
        ),
        position_cell=number(
            ob, "position_cell", f"{path}.observer", df.observer.position_cell, lo=0.0, hi=4.0
        ),
        prior_bandwidth=vec3(ob, "prior_bandwidth", f"{path}.observer", df.observer.prior_bandwidth, lo=0.0),
        position_gain=number(
            ob, "position_gain", f"{path}.observer", df.observer.position_gain, lo=0.0, hi=1.0
        ),
    )
    if observer.position_gain > 0.0 and observer.position_cell == 0.0:
        raise ConfigError(
            f"{path}.observer.position_gain",
            "corrects the velocity by the position cell: needs position_cell > 0",
        )

    pg = f"{path}.gftsm"
    g = section(d.get("gftsm"), pg, required=False)
    check_keys(g, pg, {"alpha", "beta", "p", "o", "eps"})
    gftsm = GftsmConfig(
        alpha=vec3(g, "alpha", pg, df.gftsm.alpha, lo=0.0, lo_open=True),
        beta=vec3(g, "beta", pg, df.gftsm.beta, lo=0.0),
        p=number(g, "p", pg, df.gftsm.p, lo=0.0, lo_open=True),
        o=number(g, "o", pg, df.gftsm.o, lo=0.0, lo_open=True),
        eps=number(g, "eps", pg, df.gftsm.eps, lo=0.0, lo_open=True),
    )
    if not gftsm.p > gftsm.o:
        raise ConfigError(f"{pg}.o", f"expected o < p (p/o > 1, eq. 21), got o={gftsm.o:g}, p={gftsm.p:g}")

    pr = f"{path}.reaching"
    r = section(d.get("reaching"), pr, required=False)
    check_keys(r, pr, {"mu1", "mu2", "k1", "k2", "z"})
    reaching = ReachingConfig(
        mu1=number(r, "mu1", pr, df.reaching.mu1, lo=0.0),
        mu2=number(r, "mu2", pr, df.reaching.mu2, lo=0.0),
        k1=vec3(r, "k1", pr, df.reaching.k1, lo=0.0),
        k2=vec3(r, "k2", pr, df.reaching.k2, lo=0.0),
        z=number(r, "z", pr, df.reaching.z, lo=0.0, lo_open=True, hi=1.0),
    )

    pi = f"{path}.impfal"
    im = section(d.get("impfal"), pi, required=False)
    check_keys(im, pi, {"b", "c", "d", "f1", "f2"})
    impfal = ImpfalConfig(
        b=number(im, "b", pi, df.impfal.b, lo=0.0, lo_open=True, hi=1.0),
        c=number(im, "c", pi, df.impfal.c, lo=0.0, lo_open=True),
        d=number(im, "d", pi, df.impfal.d, lo=0.0, lo_open=True),
        f1=number(im, "f1", pi, df.impfal.f1, lo=0.0, lo_open=True),
        f2=number(im, "f2", pi, df.impfal.f2, lo=0.0),
    )
    if not impfal.d > impfal.c:
        raise ConfigError(f"{pi}.d", f"expected d > c (eq. 28 zones), got c={impfal.c:g}, d={impfal.d:g}")

    pl = f"{path}.lsmc"
    ls = section(d.get("lsmc"), pl, required=False)
    check_keys(ls, pl, {"lam"})
    lsmc = LsmcConfig(lam=vec3(ls, "lam", pl, df.lsmc.lam, lo=0.0, lo_open=True))

    pn = f"{path}.nftsmc"
    nf = section(d.get("nftsmc"), pn, required=False)
    check_keys(nf, pn, {"alpha", "beta", "gamma", "p", "q"})
    nftsmc = NftsmcConfig(
        alpha=number(nf, "alpha", pn, df.nftsmc.alpha, lo=0.0, lo_open=True),
        beta=number(nf, "beta", pn, df.nftsmc.beta, lo=0.0, lo_open=True),
        gamma=number(nf, "gamma", pn, df.nftsmc.gamma, lo=1.0),
        p=number(nf, "p", pn, df.nftsmc.p, lo=0.0, lo_open=True),
        q=number(nf, "q", pn, df.nftsmc.q, lo=0.0, lo_open=True),
    )
    ratio = nftsmc.p / nftsmc.q
    if not 1.0 < ratio < 2.0:
        raise ConfigError(f"{pn}.p", f"expected 1 < p/q < 2 (NFTSM), got p/q = {ratio:g}")
    if not nftsmc.gamma > ratio:
        raise ConfigError(f"{pn}.gamma", f"expected gamma > p/q = {ratio:g}, got {nftsmc.gamma:g}")

    pc = f"{path}.ctpd"
    ct = section(d.get("ctpd"), pc, required=False)
    check_keys(ct, pc, {"kp", "kd"})
    ctpd = CtpdConfig(kp=vec3(ct, "kp", pc, df.ctpd.kp, lo=0.0), kd=vec3(ct, "kd", pc, df.ctpd.kd, lo=0.0))

    pf = f"{path}.friction_ff"
    ff = section(d.get("friction_ff"), pf, required=False)
    check_keys(ff, pf, {"coulomb", "viscous", "band", "adapt", "adapt_speed"})
    fdf = df.friction_ff
    friction_ff = FrictionFfConfig(
        coulomb=vec3(ff, "coulomb", pf, fdf.coulomb, lo=0.0),
        viscous=vec3(ff, "viscous", pf, fdf.viscous, lo=0.0),
        band=number(ff, "band", pf, fdf.band, lo=0.0, lo_open=True),
        adapt=number(ff, "adapt", pf, fdf.adapt, lo=0.0, hi=1.0),
        adapt_speed=number(ff, "adapt_speed", pf, fdf.adapt_speed, lo=0.0, lo_open=True, hi=10.0),
    )

    pk = f"{path}.contact"
    co = section(d.get("contact"), pk, required=False)
    check_keys(
        co,
        pk,
        {
            "enabled",
            "threshold",
            "cycles",
            "baseline_s",
            "reaction",
            "arm_s",
            "stick_band",
            "noise_k",
            "noise_s",
        },
    )
    cdf = df.contact
    cycles = co.get("cycles", cdf.cycles)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or not 1 <= cycles <= 1000:
        raise ConfigError(f"{pk}.cycles", f"expected a whole number of cycles in 1..1000, got {cycles!r}")
    contact = ContactConfig(
        enabled=flag(co, "enabled", pk, cdf.enabled),
        threshold=vec3(co, "threshold", pk, cdf.threshold, lo=0.0, lo_open=True),
        cycles=cycles,
        baseline_s=number(co, "baseline_s", pk, cdf.baseline_s, lo=0.0, lo_open=True),
        reaction=choice(co, "reaction", pk, CONTACT_REACTIONS, cdf.reaction),
        arm_s=number(co, "arm_s", pk, cdf.arm_s, lo=0.0, hi=60.0),
        stick_band=number(co, "stick_band", pk, cdf.stick_band, lo=0.0, lo_open=True),
        noise_k=number(co, "noise_k", pk, cdf.noise_k, lo=0.0, hi=100.0),
        noise_s=number(co, "noise_s", pk, cdf.noise_s, lo=0.0, lo_open=True, hi=600.0),
    )

    return ControllerConfig(
        name=choice(d, "name", path, CONTROLLER_NAMES, df.name),
        rate_hz=number(d, "rate_hz", path, df.rate_hz, lo=1.0, hi=20000.0),
        hbar=hbar,
        torque_limit=vec3(d, "torque_limit", path, df.torque_limit, lo=0.0, lo_open=True, allow_inf=True),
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
