"""The ``controller`` config section: law, gains and observer, as frozen dataclasses (each gain's source:
FOUND in the paper, or CHOSEN, with docs/controller.md's section); each key within its bound, whose table
is control/bounds.py (docs/controller.md, "Gain bounds")."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Annotated, Any

from ndoarm.config import ConfigError, FieldError, Key, Vec3, load
from ndoarm.control.bounds import BOUNDS, TORQUE_BOUNDS, check_torque
from ndoarm.control.bounds import key as _b
from ndoarm.control.options import BacklashConfig, NotchConfig, PayloadConfig, RippleFfConfig

# --- controller ---------------------------------------------------------------------------------------

CONTROLLERS = "ndoarm.control.controllers:CONTROLLERS"  # the law's name: a key of that registry
OBSERVER_STRUCTURES = ("lower-triangular", "diagonal")
OBSERVER_KINDS = ("paper", "momentum")
CONTACT_REACTIONS = ("fault", "stop")


@dataclass(frozen=True, slots=True)
class ObserverConfig:
    gain: Annotated[float, _b("observer.gain", "p = gain L qd (eq. 8d); FOUND: 456")] = 456.0
    structure: Annotated[
        str, Key("L: unit lower-triangular (FOUND) or diagonal (CHOSEN option)", choices=OBSERVER_STRUCTURES)
    ] = "lower-triangular"
    feedback_delay: Annotated[
        int,
        Key(
            "samples between a torque command and the feedback that first shows it; 1 for MIT-mode motors,"
            " which reply with the state at the command's arrival (CHOSEN)",
            "samples",
            0,
            1,
            expect="0 or 1 (samples)",
        ),
    ] = 1
    kind: Annotated[
        str,
        Key("paper: eqs. 5-8; momentum: the generalized-momentum form (8f, CHOSEN)", choices=OBSERVER_KINDS),
    ] = "paper"
    bandwidth: Annotated[
        Vec3 | None,
        _b(
            "observer.bandwidth",
            "the momentum observer's bandwidth per joint",
            "rad/s",
            default_note="rate_hz / 5",
        ),
    ] = None
    second_stage: Annotated[bool, Key("a second first-order stage at the same bandwidth (8f, CHOSEN)")] = True
    velocity_cell: Annotated[
        float,
        _b("observer.velocity_cell", "half-width of the velocity cell the estimate is kept in (8h)", "LSB"),
    ] = 0.5
    position_cell: Annotated[float, _b("observer.position_cell", "the same for the position (8h)", "LSB")] = (
        0.5
    )
    prior_bandwidth: Annotated[
        Vec3, _b("observer.prior_bandwidth", "the prior's filter of D_hat (8h); 0: D_hat itself", "rad/s")
    ] = (0.0, 0.0, 0.0)
    position_gain: Annotated[
        float,
        _b(
            "observer.position_gain",
            "share of the position clamp's correction that corrects the velocity (8l)",
        ),
    ] = 0.0

    def __post_init__(self) -> None:
        if self.position_gain > 0.0 and self.position_cell == 0.0:
            raise FieldError(
                "position_gain", "corrects the velocity by the position cell: needs position_cell > 0"
            )


@dataclass(frozen=True, slots=True)
class FrictionFfConfig:  # eq. 8i; coefficients identified (ndoctl identify friction) or CHOSEN
    coulomb: Annotated[Vec3, _b("friction_ff.coulomb", "Coulomb friction feed-forward F_c (8i)", "N m")] = (
        0.0,
        0.0,
        0.0,
    )
    viscous: Annotated[
        Vec3, _b("friction_ff.viscous", "viscous friction feed-forward F_v (8i)", "N m s/rad")
    ] = (
        0.0,
        0.0,
        0.0,
    )
    band: Annotated[float, _b("friction_ff.band", "the tanh width of the Coulomb term's sign", "rad/s")] = (
        0.01
    )
    adapt: Annotated[
        float, _b("friction_ff.adapt", "share of the Coulomb mismatch corrected at a reversal (8k); 0: off")
    ] = 0.0
    adapt_speed: Annotated[
        float,
        _b("friction_ff.adapt_speed", "D' is compared below and above this reference speed (8k)", "rad/s"),
    ] = 0.05

    @property
    def active(self) -> bool:
        return any(self.coulomb) or any(self.viscous)


@dataclass(frozen=True, slots=True)
class ContactConfig:  # eq. 8j, CHOSEN
    enabled: Annotated[bool, Key("detect a contact from the external-torque residual (8j)")] = False
    threshold: Annotated[
        Vec3, _b("contact.threshold", "residual beyond its baseline that counts as a contact", "N m")
    ] = (1.0, 1.0, 1.0)
    cycles: Annotated[
        int,
        _b(
            "contact.cycles",
            "consecutive cycles beyond the threshold",
            "cycles",
            expect="a whole number of cycles 1..1000",
        ),
    ] = 3
    baseline_s: Annotated[
        float, _b("contact.baseline_s", "time constant of the residual's level-and-trend baseline", "s")
    ] = 0.25
    reaction: Annotated[
        str, Key("fault: zero torque; stop: hold the measured pose", choices=CONTACT_REACTIONS)
    ] = "fault"
    arm_s: Annotated[float, _b("contact.arm_s", "the baseline is learned this long after a reset", "s")] = 1.0
    stick_band: Annotated[
        float,
        _b("contact.stick_band", "below this speed the threshold widens towards 2 F_c (sticking)", "rad/s"),
    ] = 0.1
    noise_k: Annotated[
        float, _b("contact.noise_k", "the threshold is at least this many rms of the residual's deviation")
    ] = 5.0
    noise_s: Annotated[float, _b("contact.noise_s", "the time constant of that rms", "s")] = 5.0


@dataclass(frozen=True, slots=True)
class GftsmConfig:  # eq. 21; all CHOSEN (controller.md 2.6)
    alpha: Annotated[Vec3, _b("gftsm.alpha", "the surface's linear rate (eq. 21)", "1/s")] = (7.0, 7.0, 7.0)
    beta: Annotated[Vec3, _b("gftsm.beta", "the surface's power-term rate (eq. 21)", "1/s")] = (2.0, 2.0, 2.0)
    p: Annotated[float, _b("gftsm.p", "exponent o/p's denominator (eq. 21); o < p")] = 9.0
    o: Annotated[float, _b("gftsm.o", "exponent o/p's numerator (eq. 21)")] = 5.0
    eps: Annotated[float, _b("gftsm.eps", "decision 3's floor on |e| in |e|^(o/p - 1)", "rad")] = 1e-3

    def __post_init__(self) -> None:
        if not self.p > self.o:
            raise FieldError("o", f"expected o < p (p/o > 1, eq. 21), got o={self.o:g}, p={self.p:g}")


@dataclass(frozen=True, slots=True)
class ReachingConfig:  # eqs. 26-27, 29; all CHOSEN
    mu1: Annotated[float, _b("reaching.mu1", "weight of the linear term (eq. 26)")] = 0.5
    mu2: Annotated[float, _b("reaching.mu2", "weight of the power term (eq. 26)")] = 0.5
    k1: Annotated[Vec3, _b("reaching.k1", "the reaching law's proportional gain (eq. 27)", "1/s")] = (
        30.0,
        30.0,
        30.0,
    )
    k2: Annotated[Vec3, _b("reaching.k2", "the reaching law's switching gain (eq. 27)", "rad/s^2")] = (
        80.0,
        60.0,
        40.0,
    )
    z: Annotated[float, _b("reaching.z", "the power law's exponent (eq. 26)")] = 0.5


@dataclass(frozen=True, slots=True)
class ImpfalConfig:  # eq. 28; all CHOSEN
    b: Annotated[float, _b("impfal.b", "the fal function's exponent (eq. 28)")] = 0.5
    c: Annotated[float, _b("impfal.c", "the linear zone's half-width (eq. 28)", "rad/s")] = 0.02
    d: Annotated[float, _b("impfal.d", "where the strengthened zone starts (eq. 28); d > c", "rad/s")] = 1.0
    f1: Annotated[float, _b("impfal.f1", "the fal zone's gain (eq. 28)")] = 1.0
    f2: Annotated[float, _b("impfal.f2", "the strengthened zone's gain (eq. 28)")] = 1.0

    def __post_init__(self) -> None:
        if not self.d > self.c:
            raise FieldError("d", f"expected d > c (eq. 28 zones), got c={self.c:g}, d={self.d:g}")


@dataclass(frozen=True, slots=True)
class LsmcConfig:  # controller.md 2.4; L FOUND
    lam: Annotated[Vec3, _b("lsmc.lam", "the linear surface's rate (NDO-LSMC)", "1/s")] = (5.0, 5.0, 5.0)


@dataclass(frozen=True, slots=True)
class NftsmcConfig:  # controller.md 2.4; FOUND values, CHOSEN coefficient convention
    alpha: Annotated[float, _b("nftsmc.alpha", "the NFTSM surface's linear coefficient")] = 7.0
    beta: Annotated[float, _b("nftsmc.beta", "the NFTSM surface's power coefficient")] = 2.0
    gamma: Annotated[float, _b("nftsmc.gamma", "the NFTSM surface's position exponent; gamma > p/q")] = 2.0
    p: Annotated[float, _b("nftsmc.p", "the velocity exponent p/q's numerator; 1 < p/q < 2")] = 9.0
    q: Annotated[float, _b("nftsmc.q", "the velocity exponent p/q's denominator")] = 5.0

    def __post_init__(self) -> None:
        ratio = self.p / self.q
        if not 1.0 < ratio < 2.0:
            raise FieldError("p", f"expected 1 < p/q < 2 (NFTSM), got p/q = {ratio:g}")
        if not self.gamma > ratio:
            raise FieldError("gamma", f"expected gamma > p/q = {ratio:g}, got {self.gamma:g}")


@dataclass(frozen=True, slots=True)
class CtpdConfig:  # CHOSEN baseline: critically damped at 20 rad/s
    kp: Annotated[Vec3, _b("ctpd.kp", "the computed-torque PD baseline's stiffness wn^2", "1/s^2")] = (
        400.0,
        400.0,
        400.0,
    )
    kd: Annotated[Vec3, _b("ctpd.kd", "its damping 2 zeta wn", "1/s")] = (40.0, 40.0, 40.0)


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    name: Annotated[str, Key("the control law", choices=CONTROLLERS)] = "ndo-bgftsmc"
    rate_hz: Annotated[float, _b("rate_hz", "the loop's rate", "Hz")] = 1000.0
    hbar: float = field(default=0.98, metadata={"config": False})  # FOUND: M0 = hbar M (model_error.hbar)
    torque_limit: Annotated[
        Vec3,
        _b("torque_limit", "the controller's own saturation per joint", "N m", inf=True),
    ] = (math.inf, math.inf, math.inf)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    gftsm: GftsmConfig = field(default_factory=GftsmConfig)
    reaching: ReachingConfig = field(default_factory=ReachingConfig)
    impfal: ImpfalConfig = field(default_factory=ImpfalConfig)
    lsmc: LsmcConfig = field(default_factory=LsmcConfig)
    nftsmc: NftsmcConfig = field(default_factory=NftsmcConfig)
    ctpd: CtpdConfig = field(default_factory=CtpdConfig)
    delay_compensation: Annotated[
        bool, Key("predict the one-sample-old reply to the command instant (8g, CHOSEN; feedback_delay = 1)")
    ] = True
    predict_missing: Annotated[
        int,
        _b(
            "predict_missing",
            "a missing reply predicted by the model (8n) for up to this many cycles in a row; 0: zero torque",
            "cycles",
            expect="a whole number of cycles 0..3",
        ),
    ] = 0
    friction_ff: FrictionFfConfig = field(default_factory=FrictionFfConfig)
    ripple_ff: RippleFfConfig = field(default_factory=RippleFfConfig)
    notch: NotchConfig = field(default_factory=NotchConfig)
    backlash: BacklashConfig = field(default_factory=BacklashConfig)
    payload: PayloadConfig = field(default_factory=PayloadConfig)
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


def check_rates(c: ControllerConfig, path: str = "controller") -> None:
    """The bounds that scale with the rate (control/bounds.py ``per_period``), at the configured rate."""
    for key, b in BOUNDS.items():
        if not b.per_period:
            continue
        sub, leaf = key.split(".")
        v = getattr(getattr(c, sub), leaf)
        if v is None:
            continue
        hi = b.hi_at(c.rate_hz)
        xs = v if isinstance(v, tuple) else (v,)
        for i, x in enumerate(xs):
            if hi is not None and x > hi:
                where = f"{path}.{key}" + (f"[{i}]" if len(set(xs)) > 1 else "")  # one number: no index
                lo = f" {'>' if b.lo_open else '>='} {b.lo:g}" if b.lo is not None else ""
                raise ConfigError(
                    where, f"expected a number{lo} <= {hi:g}, got {x!r} (at {c.rate_hz:g} Hz: {b.why})"
                )


def parse_controller(d: Any, path: str = "controller", hbar: float = 0.98) -> ControllerConfig:
    """The section against the schema (each key within its bound, control/bounds.py), the bounds that
    scale with the rate, then ``TORQUE_BOUNDS`` against the section's own torque limit; ConfigError
    naming the key otherwise."""
    c = load(ControllerConfig, d, path)
    if c.ripple_ff.enabled and c.observer.kind != "momentum":
        raise ConfigError(
            f"{path}.ripple_ff.enabled",
            f"the ripple feed-forward learns from the momentum observer (8m): needs observer.kind momentum,"
            f" got {c.observer.kind!r}",
        )
    if c.payload.apply_s < c.period:
        raise ConfigError(f"{path}.payload.apply_s", f"shorter than a cycle ({c.period:g} s)")
    if c.payload.start_kg > c.payload.max_kg:
        raise ConfigError(f"{path}.payload.start_kg", f"above payload.max_kg ({c.payload.max_kg:g} kg)")
    r = c.ripple_ff
    for j in range(3):
        if math.hypot(r.start_sin[j], r.start_cos[j]) > r.max_amplitude[j]:
            where = f"{path}.ripple_ff.start_{'sin' if r.start_sin[j] else 'cos'}[{j}]"
            raise ConfigError(
                where, f"the start's amplitude is beyond max_amplitude ({r.max_amplitude[j]:g} N m)"
            )
    check_rates(c, path)
    check_torque(c, c.torque_limit, path)
    return replace(c, hbar=hbar)


__all__ = ["BOUNDS", "TORQUE_BOUNDS", "ControllerConfig", "check_rates", "parse_controller"]
