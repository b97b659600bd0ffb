"""The bound of every gain of the ``controller`` section, as data in one place (docs/controller.md,
"Gain bounds"): the range of each key (``BOUNDS``, checked by control/gains.py ``parse_controller`` as
it reads the key) and the torque a gain commands at the largest plausible error, which must stay
within the torque limit (``TORQUE_BOUNDS``, checked by ``check_torque`` on the parsed section, in the
config and at run time, daemon/gains.py). Each bound says where it comes from: CHOSEN (a judgement,
stated as such), FOUND (the paper) or derived (from the law's own form or the loop's rate).

A range's ``hi`` may scale with the loop rate: ``per_period`` bounds a bandwidth w by w T <= x (the
Nyquist rate is pi / T), ``power`` 2 bounds a squared one (a stiffness, wn^2)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ndoarm.config import ConfigError, Key
from ndoarm.control.switching import ImpFal

# CHOSEN: the largest plausible sliding variable s (rad/s): the GFTSM surface (alpha 7, beta 2,
# o/p 5/9) of an arm at rest at the default tracking-error limit 0.3 rad, 7 * 0.3 + 2 * 0.3^(5/9) = 3.1.
S_MAX = 3.0
# CHOSEN: the largest plausible joint speed (rad/s), the safety section's default velocity_limit.
V_MAX = 10.0
# CHOSEN: the torque scale (N m) the torque bounds use where torque_limit is inf (paper-sim: no
# actuator limit, as in the paper); twice the 500 N m spike the paper's own setting makes at t = 0.
UNLIMITED_TORQUE = 1000.0
WT_MAX = 0.5  # CHOSEN: a bandwidth times the period, w T <= 0.5 (pi/T / 6.3: well below Nyquist)


@dataclass(frozen=True, slots=True)
class Bound:
    """The range of one key (each of a Vec3's three numbers)."""

    lo: float | None
    hi: float | None
    source: str  # CHOSEN, FOUND or derived
    why: str
    lo_open: bool = False
    per_period: bool = False  # hi is a bound on x T: hi / T
    power: int = 1  # (hi / T)^power

    def hi_at(self, rate_hz: float) -> float | None:
        if self.hi is None or not self.per_period:
            return self.hi
        return (self.hi * rate_hz) ** self.power

    def kw(self, rate_hz: float) -> dict[str, Any]:
        """The keyword arguments of config.number / vec3."""
        return {"lo": self.lo, "hi": self.hi_at(rate_hz), "lo_open": self.lo_open}


_BW = f"w T <= {WT_MAX:g}: well below the loop's Nyquist rate pi/T"
BOUNDS: dict[str, Bound] = {
    "rate_hz": Bound(1.0, 20000.0, "CHOSEN", "the loop's rate; a law's rate is a restart"),
    "torque_limit": Bound(
        0.0,
        None,
        "derived",
        "positive or inf; at most the safety's (motor peak through the gear)",
        lo_open=True,
    ),
    "observer.gain": Bound(
        0.0,
        1e4,
        "CHOSEN",
        "22x the paper's 456 (FOUND); the L-stable 8d is the one-interval D-bar long before",
        lo_open=True,
    ),
    "observer.bandwidth": Bound(
        0.0, WT_MAX, "CHOSEN", _BW + " (5.5: w T = 0.2 doubles D-hat's noise)", lo_open=True, per_period=True
    ),
    "observer.prior_bandwidth": Bound(0.0, WT_MAX, "CHOSEN", _BW, per_period=True),
    "observer.feedback_delay": Bound(0.0, 1.0, "derived", "samples: 0 or 1 (MIT-mode replies: 1)"),
    "observer.velocity_cell": Bound(
        0.0, 4.0, "CHOSEN", "reply LSBs; 0.5 is the rounding's, 1 a truncation's"
    ),
    "observer.position_cell": Bound(0.0, 4.0, "CHOSEN", "reply LSBs, as velocity_cell"),
    "observer.position_gain": Bound(0.0, 1.0, "derived", "a share of the clamp's correction (8l)"),
    "gftsm.alpha": Bound(
        0.0, WT_MAX, "CHOSEN", "the surface's linear rate (1/s), " + _BW, lo_open=True, per_period=True
    ),
    "gftsm.beta": Bound(
        0.0, WT_MAX, "CHOSEN", "the power term's rate at |e| = 1 rad, as alpha", per_period=True
    ),
    "gftsm.p": Bound(0.0, 100.0, "CHOSEN", "an exponent's numerator (the law uses o/p); o < p", lo_open=True),
    "gftsm.o": Bound(0.0, 100.0, "CHOSEN", "as p; o < p (eq. 21)", lo_open=True),
    "gftsm.eps": Bound(
        0.0, 0.1, "CHOSEN", "decision 3's floor on |e| (rad): a floor near e = 0", lo_open=True
    ),
    "reaching.mu1": Bound(0.0, 1.0, "CHOSEN", "a weight of eq. 26's weighted sum"),
    "reaching.mu2": Bound(0.0, 1.0, "CHOSEN", "as mu1"),
    "reaching.z": Bound(0.0, 1.0, "derived", "the power law's exponent, 0 < z <= 1", lo_open=True),
    "reaching.k1": Bound(0.0, None, "derived", "TORQUE_BOUNDS: mu1 k1 S_MAX within the torque limit"),
    "reaching.k2": Bound(0.0, None, "derived", "TORQUE_BOUNDS: the k2 term at S_MAX within the torque limit"),
    "impfal.b": Bound(0.0, 1.0, "derived", "eq. 28's fal exponent, 0 < b <= 1", lo_open=True),
    "impfal.c": Bound(0.0, 1.0, "CHOSEN", "the linear zone (rad/s), inside S_MAX; c < d", lo_open=True),
    "impfal.d": Bound(0.0, 10.0, "CHOSEN", "the strengthened zone's start (rad/s); d > c", lo_open=True),
    "impfal.f1": Bound(
        0.0, 10.0, "CHOSEN", "a shape's gain (1 in the configs); the torque's gain is k2", lo_open=True
    ),
    "impfal.f2": Bound(0.0, 10.0, "CHOSEN", "as f1"),
    "lsmc.lam": Bound(
        0.0, WT_MAX, "CHOSEN", "the surface's rate (1/s), " + _BW, lo_open=True, per_period=True
    ),
    "nftsmc.alpha": Bound(0.0, 100.0, "CHOSEN", "a coefficient of the surface (7 FOUND)", lo_open=True),
    "nftsmc.beta": Bound(0.01, 100.0, "CHOSEN", "as alpha (2 FOUND); the law divides by it"),
    "nftsmc.gamma": Bound(1.0, 10.0, "CHOSEN", "an exponent (2 FOUND); gamma > p/q"),
    "nftsmc.p": Bound(0.0, 100.0, "CHOSEN", "an exponent's numerator; 1 < p/q < 2", lo_open=True),
    "nftsmc.q": Bound(0.0, 100.0, "CHOSEN", "as p", lo_open=True),
    "ctpd.kp": Bound(0.0, 1.0, "CHOSEN", "(1/s^2): wn T <= 1, wn = sqrt(kp)", per_period=True, power=2),
    "ctpd.kd": Bound(
        0.0, 1.0, "CHOSEN", "(1/s): kd T <= 1, a sampled loop on one-sample-old feedback", per_period=True
    ),
    "friction_ff.coulomb": Bound(0.0, None, "derived", "TORQUE_BOUNDS: within the torque limit"),
    "friction_ff.viscous": Bound(0.0, None, "derived", "TORQUE_BOUNDS: at V_MAX within the torque limit"),
    "friction_ff.band": Bound(0.0, 1.0, "CHOSEN", "tanh's width (rad/s): still a sign", lo_open=True),
    "friction_ff.adapt": Bound(0.0, 1.0, "derived", "a share of the mismatch (8k)"),
    "friction_ff.adapt_speed": Bound(0.0, 10.0, "CHOSEN", "rad/s: a reversal's neighbourhood", lo_open=True),
    "contact.threshold": Bound(0.0, None, "derived", "TORQUE_BOUNDS: within the torque limit", lo_open=True),
    "contact.cycles": Bound(1.0, 1000.0, "CHOSEN", "cycles: at most 1 s at 1 kHz"),
    "contact.baseline_s": Bound(0.0, 60.0, "CHOSEN", "s: slower than any contact", lo_open=True),
    "contact.arm_s": Bound(0.0, 60.0, "CHOSEN", "s of learning before a contact may be reported"),
    "contact.stick_band": Bound(0.0, 10.0, "CHOSEN", "rad/s, as adapt_speed", lo_open=True),
    "contact.noise_k": Bound(0.0, 100.0, "CHOSEN", "rms of the residual's own noise"),
    "contact.noise_s": Bound(0.0, 600.0, "CHOSEN", "s", lo_open=True),
    "predict_missing": Bound(0.0, 3.0, "CHOSEN", "cycles: the safety's default max_missed_replies"),
    "ripple_ff.cycles": Bound(
        0.0, 10_000.0, "CHOSEN", "1/rev: a 21-pole-pair motor behind 9:1, 6th harmonic: 1134"
    ),
    "ripple_ff.gain": Bound(0.0, 100.0, "CHOSEN", "1/s: settles in about 2 / gain"),
    "ripple_ff.min_rate_hz": Bound(0.1, 1000.0, "CHOSEN", "Hz: up to the loop's rate"),
    "ripple_ff.max_amplitude": Bound(0.0, 1000.0, "CHOSEN", "N m: as the friction's bound"),
    "ripple_ff.start_sin": Bound(-1000.0, 1000.0, "CHOSEN", "N m: within max_amplitude (checked)"),
    "ripple_ff.start_cos": Bound(-1000.0, 1000.0, "CHOSEN", "N m: within max_amplitude (checked)"),
    "notch.frequency_hz": Bound(
        0.0, 0.49, "CHOSEN", "Hz, f T <= 0.49: below the loop's Nyquist rate 1 / (2 T)", per_period=True
    ),
    "backlash.play": Bound(0.0, 0.1, "CHOSEN", "rad, as arm.compliance.backlash: 6 degrees"),
    "backlash.torque_band": Bound(0.0, 1000.0, "CHOSEN", "N m: as the friction's bound", lo_open=True),
    "payload.start_kg": Bound(0.0, 1000.0, "CHOSEN", "kg: as the arm's masses (within max_kg, checked)"),
    "payload.max_kg": Bound(0.0, 1000.0, "CHOSEN", "kg: as the arm's masses"),
    "payload.forget_s": Bound(0.0, 600.0, "CHOSEN", "s: slower than the observer", lo_open=True),
    "payload.apply_s": Bound(0.0, 10.0, "CHOSEN", "s: at least one cycle", lo_open=True),
    "payload.max_rate": Bound(0.0, 100.0, "CHOSEN", "kg/s", lo_open=True),
    "payload.min_excitation": Bound(0.0, 1000.0, "CHOSEN", "N m/kg", lo_open=True),
    "payload.p0": Bound(0.0, 1e6, "CHOSEN", "kg^2", lo_open=True),
    "notch.q": Bound(0.1, 10.0, "CHOSEN", "the notch's width f / q: 10 f to f / 10", lo_open=False),
}


def _impfal_at(c: Any, s: float) -> float:
    i = c.impfal
    return ImpFal(i.b, i.c, i.d, i.f1, i.f2)(s)


@dataclass(frozen=True, slots=True)
class TorqueBound:
    """The torque (N m) a key commands on joint i at the largest plausible error, from the parsed section."""

    key: str
    what: str
    torque: Callable[[Any, int], float]


TORQUE_BOUNDS: tuple[TorqueBound, ...] = (
    TorqueBound(
        "reaching.k1",
        f"mu1 k1 S_MAX (S_MAX = {S_MAX:g} rad/s, CHOSEN)",
        lambda c, i: c.reaching.mu1 * c.reaching.k1[i] * S_MAX,
    ),
    TorqueBound(
        "reaching.k2",
        f"k2 (mu1 + mu2 S_MAX^z) Imp-fal(S_MAX) (S_MAX = {S_MAX:g} rad/s, CHOSEN)",
        lambda c, i: (
            c.reaching.k2[i] * (c.reaching.mu1 + c.reaching.mu2 * S_MAX**c.reaching.z) * _impfal_at(c, S_MAX)
        ),
    ),
    TorqueBound(
        "friction_ff.coulomb",
        "F_c (x 2 with adapt, the adaptation's bound, 8k)",
        lambda c, i: c.friction_ff.coulomb[i] * (2.0 if c.friction_ff.adapt > 0.0 else 1.0),
    ),
    TorqueBound(
        "friction_ff.viscous",
        f"that F_c + F_v V_MAX (V_MAX = {V_MAX:g} rad/s, CHOSEN)",
        lambda c, i: (
            c.friction_ff.coulomb[i] * (2.0 if c.friction_ff.adapt > 0.0 else 1.0)
            + c.friction_ff.viscous[i] * V_MAX
        ),
    ),
    TorqueBound(
        "contact.threshold",
        "the threshold (a contact beyond the torque limit is never seen)",
        lambda c, i: c.contact.threshold[i],
    ),
)


def torque_scale(limit: float) -> float:
    return limit if math.isfinite(limit) else UNLIMITED_TORQUE


def check_torque(c: Any, torque_limit: tuple[float, float, float], path: str = "controller") -> None:
    """ConfigError naming the key and joint whose torque at the largest plausible error exceeds the
    torque limit (``UNLIMITED_TORQUE`` where the limit is inf)."""
    for b in TORQUE_BOUNDS:
        over = [i for i in range(3) if not b.torque(c, i) <= torque_scale(torque_limit[i])]
        if over:
            i = over[0]
            lim, tau = torque_scale(torque_limit[i]), b.torque(c, i)
            which = "the torque limit" if math.isfinite(torque_limit[i]) else "UNLIMITED_TORQUE (CHOSEN)"
            sub, leaf = b.key.split(".")
            v = getattr(getattr(c, sub), leaf)
            one = len(over) == 3 and isinstance(v, tuple) and len(set(v)) == 1  # the key itself, all joints
            raise ConfigError(
                f"{path}.{b.key}" + ("" if one else f"[{i}]"),
                f"{b.what} = {tau:.4g} N m exceeds {which} {lim:g} N m",
            )


def key(name: str, why: str, unit: str = "", **kw: Any) -> Key:
    """The Key of a gain: its range from control/bounds.py's table (a rate-scaled bound at the highest
    rate; ``check_rates`` applies it at the configured one)."""
    b = BOUNDS[name]
    note = f"{b.source}: {b.why}" + ("; checked at the configured rate_hz" if b.per_period else "")
    hi = None if b.per_period else b.hi  # a bound on w T: check_rates, at the configured rate
    return Key(f"{why}. Bound: {note}", unit, b.lo, hi, b.lo_open, source=b.source, **kw)
