"""The motion envelope and its governor (pure): every reference that reaches the controller, from any
source (a trajectory with its approach, the appended or requested stop, a stream, a homing move, the
held pose), passes ``Governor.step``, which guarantees per joint

- the position inside the governed range (the position limits less ``limit_margin``), *including* the
  distance a jerk-limited stop at the acceleration limit needs from the current velocity and
  acceleration: from every reference the governor gives, braking keeps the joint inside;
- |qd| <= the velocity limit, |qdd| <= the acceleration limit, |qdd[k+1] - qdd[k]| / T <= the jerk
  limit, and a position and velocity consistent with that jerk (no jump).

A proposal that satisfies all of it from the governor's last reference passes unchanged (every
validated trajectory does: ``validate`` checks a plan with the same test). One that does not is
tracked within the bounds (a second-order tracking law on the acceleration, rate-limited by the jerk
limit), and where even that would leave the safe set, the governor brakes: a jerk-limited stop whose
end lies inside the range by construction. The induction is exact: the stop from a safe state stays
safe, so the brake always has somewhere to go.

The stop profile (``stop_profile``): at most three constant-jerk segments from (v, a) to rest (v = 0,
a = 0) with |a| <= A and |jerk| <= J: jerk -J down to the peak deceleration (A, or less if the stop is
short), hold it, jerk +J back to zero exactly at v = 0; or, when the current deceleration is already too
strong to end at rest without reversing, jerk +J through zero to a small positive peak and back.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ndoarm.control.controllers import RefSample

TRACK_BANDWIDTH = 40.0  # rad/s: the tracking law's bandwidth when a proposal is shaped (CHOSEN: well
# below the loop's 3142 rad/s Nyquist rate, above the arm's closed-loop bandwidth so tracking lags little)
EPS = 1e-9  # float slack on each bound (rad, rad/s, rad/s^2): far below every LSB of the motors


@dataclass(frozen=True, slots=True)
class JointEnvelope:
    lo: float  # rad: the governed range (position limit + margin); -inf when limits do not apply
    hi: float
    v: float  # rad/s
    a: float  # rad/s^2
    j: float  # rad/s^3


@dataclass(frozen=True, slots=True)
class Envelope:
    joints: tuple[JointEnvelope, ...]
    period: float
    margin: float  # rad between the position limits and the governed range

    @staticmethod
    def from_limits(
        position_limits: Sequence[tuple[float, float]],
        velocity: Sequence[float],
        acceleration: Sequence[float],
        jerk: Sequence[float],
        margin: float,
        period: float,
    ) -> Envelope:
        js = tuple(
            JointEnvelope(lo + margin, hi - margin, v, a, j)
            for (lo, hi), v, a, j in zip(position_limits, velocity, acceleration, jerk, strict=True)
        )
        return Envelope(js, period, margin)

    @staticmethod
    def of(safety: Any, period: float) -> Envelope:
        """From a safety section (position, velocity, acceleration and jerk limits, limit_margin)."""
        return Envelope.from_limits(
            safety.position_limits,
            safety.velocity_limit,
            safety.acceleration_limit,
            safety.jerk_limit,
            safety.limit_margin,
            period,
        )


# ---------------------------------------------------------------------------------------------------
# the stop profile


def stop_profile(v: float, a: float, A: float, J: float) -> list[tuple[float, float]]:
    """The jerk-limited stop from (v, a): [(duration s, jerk rad/s^3), ...], at most three segments."""
    if v < 0.0 or (v == 0.0 and a < 0.0):
        return [(d, -j) for d, j in stop_profile(-v, -a, A, J)]
    a = min(max(a, -A), A)
    if a < 0.0 and v < a * a / (2.0 * J):  # decelerating too hard already: through zero and back
        ap = math.sqrt(max(0.0, (a * a - 2.0 * J * v) / 2.0))
        return [((ap - a) / J, J), (ap / J, -J)]
    h = v + a * a / (2.0 * J)
    if h >= A * A / J:
        ap, t2 = A, (h - A * A / J) / A
    else:
        ap, t2 = math.sqrt(max(0.0, J * v + a * a / 2.0)), 0.0
    return [((a + ap) / J, -J), (t2, 0.0), (ap / J, J)]


def _advance(p: float, v: float, a: float, j: float, t: float) -> tuple[float, float, float]:
    return p + v * t + a * t * t / 2.0 + j * t * t * t / 6.0, v + a * t + j * t * t / 2.0, a + j * t


def stop_extent(v: float, a: float, A: float, J: float) -> tuple[float, float, float]:
    """(lowest, highest displacement, highest |velocity|) over the stop from (v, a), relative to where
    it starts. Exact: the extremes lie at segment ends or where the velocity crosses zero."""
    lo = hi = 0.0
    vmax = abs(v)
    p = 0.0
    for d, j in stop_profile(v, a, A, J):
        if d <= 0.0:
            continue
        # a zero of the velocity inside the segment: v + a t + j t^2 / 2 = 0
        for t in _roots(j / 2.0, a, v):
            if 0.0 < t < d:
                x = _advance(p, v, a, j, t)[0]
                lo, hi = min(lo, x), max(hi, x)
        if j != 0.0 and 0.0 < -a / j < d:  # the velocity's extreme inside the segment
            vmax = max(vmax, abs(_advance(p, v, a, j, -a / j)[1]))
        p, v, a = _advance(p, v, a, j, d)
        lo, hi, vmax = min(lo, p), max(hi, p), max(vmax, abs(v))
    return lo, hi, vmax


def _roots(c2: float, c1: float, c0: float) -> tuple[float, ...]:
    if c2 == 0.0:
        return (-c0 / c1,) if c1 != 0.0 else ()
    disc = c1 * c1 - 4.0 * c2 * c0
    if disc < 0.0:
        return ()
    s = math.sqrt(disc)
    return ((-c1 - s) / (2.0 * c2), (-c1 + s) / (2.0 * c2))


def stop_sample(p: float, v: float, a: float, A: float, J: float, t: float) -> tuple[float, float, float]:
    """The stop from (p, v, a), t seconds on (at rest at its end once t is past it)."""
    for d, j in stop_profile(v, a, A, J):
        if t <= d:
            return _advance(p, v, a, j, t)
        p, v, a = _advance(p, v, a, j, d)
        t -= d
    return p, 0.0, 0.0


def safe(e: JointEnvelope, lo: float, hi: float, p: float, v: float, a: float) -> bool:
    """The state is inside [lo, hi] and within the bounds, and so is the whole stop from it. A
    conservative screen first (speed at most |v| + a^2 / 2J over the longest the stop can last), the
    exact extent only where the screen cannot tell."""
    if not (lo - EPS <= p <= hi + EPS and abs(v) <= e.v + EPS and abs(a) <= e.a + EPS):
        return False
    if v == 0.0 and a == 0.0:
        return True
    s = abs(v) + a * a / (2.0 * e.j)
    reach = s * (abs(a) / e.j + s / e.a + 2.0 * e.a / e.j)
    if lo <= p - reach and p + reach <= hi and s <= e.v:
        return True
    return safe_exact(e, lo, hi, p, v, a)


def safe_exact(e: JointEnvelope, lo: float, hi: float, p: float, v: float, a: float) -> bool:
    """``safe`` without the screen: the stop's exact extent."""
    if not (lo - EPS <= p <= hi + EPS and abs(v) <= e.v + EPS and abs(a) <= e.a + EPS):
        return False
    dlo, dhi, vmax = stop_extent(v, a, e.a, e.j)
    return lo - EPS <= p + dlo and p + dhi <= hi + EPS and vmax <= e.v + EPS


# ---------------------------------------------------------------------------------------------------
# the governor


PASSED, SHAPED, BRAKED = 0, 1, 2


class Governor:
    """The one path from a motion source to the controller. ``reset`` at enable (at rest at the
    measured pose); ``step`` once a cycle with the source's proposal; ``ref`` is the last reference.

    ``bounded[i]``: joint i's position limits apply (it is homed and not seeking its stop); velocity,
    acceleration and jerk bounds apply always. A reset outside the governed range (inside the margin)
    widens that joint's range to include where it is, and the range shrinks back as it moves in: the
    reference never goes further out than where it was.
    """

    def __init__(self, env: Envelope) -> None:
        self.env = env
        self.T = env.period
        n = len(env.joints)
        self.n = n
        self.p = [math.nan] * n
        self.v = [0.0] * n
        self.a = [0.0] * n
        self.lo = [j.lo for j in env.joints]
        self.hi = [j.hi for j in env.joints]
        self.ref = RefSample(tuple(self.p), tuple(self.v), tuple(self.a))  # type: ignore[arg-type]
        self.mode = [PASSED] * n  # this cycle's, per joint
        self.was_bounded = [True] * n
        self.shaped = 0  # cycles in which some joint's proposal was shaped (tracked within the bounds)
        self.braked = 0  # cycles in which some joint braked to stay inside
        T = self.T
        # per joint, the bounds of _continuous and safe as they compute them (step writes both out)
        self._bounds = [
            (
                e.j * T + EPS,
                e.a * T + EPS,
                e.v * T + EPS,
                e.j * T * T / 2.0 + EPS,
                e.j * T**3 / 6.0 + EPS,
                e.v + EPS,
                e.a + EPS,
                # the bounds pass a proposal at rest where the governor is at rest (only a NaN fails)
                e.j * T**3 / 6.0 + EPS >= 0.0 and e.v + EPS >= 0.0 and e.a + EPS >= 0.0,
            )
            for e in env.joints
        ]

    def reset(self, q: Sequence[float]) -> None:
        for i in range(self.n):
            self.p[i], self.v[i], self.a[i] = float(q[i]), 0.0, 0.0
            e = self.env.joints[i]
            self.lo[i], self.hi[i] = min(e.lo, self.p[i]), max(e.hi, self.p[i])
        self.ref = self._sample()

    def shift(self, i: int, delta: float) -> None:
        """Joint i's angles moved by ``delta`` (a new calibration): the reference moves with them."""
        self.p[i] += delta

    def _sample(self) -> RefSample:
        p, v, a = self.p, self.v, self.a
        return RefSample(tuple(p), tuple(v), tuple(a))  # type: ignore[arg-type]

    def step(self, prop: RefSample, bounded: Sequence[bool]) -> RefSample:
        """The proposal through the envelope. ``_continuous`` and ``safe`` written out on locals (every
        cycle; tests/test_envelope.py checks the written-out decisions against the two functions)."""
        T = self.T
        any_shaped = any_braked = False
        P, V, Acc, LO, HI, WB, MODE = self.p, self.v, self.a, self.lo, self.hi, self.was_bounded, self.mode
        joints, bounds = self.env.joints, self._bounds
        pq, pqd, pqdd = prop
        for i in range(self.n):
            e = joints[i]
            p, v, a = P[i], V[i], Acc[i]
            b = bounded[i]
            if b and not WB[i]:  # limits apply from now: from where it is
                LO[i], HI[i] = min(e.lo, p), max(e.hi, p)
            WB[i] = b
            lo, hi = (LO[i], HI[i]) if b else (-math.inf, math.inf)
            pp, pv, pa = pq[i], pqd[i], pqdd[i]
            jT, aT, vT, jT2, jT3, vE, aE, rest = bounds[i]
            mode = PASSED
            if rest and pp == p and pv == 0.0 and pa == 0.0 and v == 0.0 and a == 0.0:
                # held at rest (HOLD): continuous whatever the bounds; safe where it is inside
                if not lo - EPS <= pp <= hi + EPS:
                    mode = SHAPED
            # _continuous: the proposal is where a motion with |jerk| <= J goes from (p, v, a) in T
            elif not (
                _isfinite(pp)
                and _isfinite(pv)
                and _isfinite(pa)
                and not abs(pa - a) > jT
                and not abs(pv - v) > aT
                and not abs(pp - p) > vT
                and not abs(pv - v - (a + pa) * T / 2.0) > jT2
                and abs(pp - p - v * T - (2.0 * a + pa) * T * T / 6.0) <= jT3
            ) or not (lo - EPS <= pp <= hi + EPS and abs(pv) <= vE and abs(pa) <= aE):
                mode = SHAPED
            elif not (pv == 0.0 and pa == 0.0):
                sp = abs(pv) + pa * pa / (2.0 * e.j)
                reach = sp * (abs(pa) / e.j + sp / e.a + 2.0 * e.a / e.j)
                if not (lo <= pp - reach and pp + reach <= hi and sp <= e.v) and not safe_exact(
                    e, lo, hi, pp, pv, pa
                ):
                    mode = SHAPED
            if mode == PASSED:
                P[i], V[i], Acc[i] = pp, pv, pa
            else:
                (P[i], V[i], Acc[i]), mode = _track(e, T, lo, hi, p, v, a, pp, pv, pa)
                any_shaped |= mode == SHAPED
                any_braked |= mode == BRAKED
            MODE[i] = mode
            if b and (LO[i] != e.lo or HI[i] != e.hi):  # a widened range shrinks back as the joint moves in
                x = P[i]  # min(e.lo, max(lo, x)) and max(e.hi, min(hi, x)), as conditionals
                y = x if x > LO[i] else LO[i]
                LO[i] = y if y < e.lo else e.lo
                y = x if x < HI[i] else HI[i]
                HI[i] = y if y > e.hi else e.hi
        self.shaped += any_shaped
        self.braked += any_braked
        if self.n == 3:
            self.ref = _new_ref(RefSample, ((P[0], P[1], P[2]), (V[0], V[1], V[2]), (Acc[0], Acc[1], Acc[2])))
        else:
            self.ref = self._sample()
        return self.ref


_isfinite = math.isfinite
_new_ref = tuple.__new__  # RefSample(...) without the generated __new__


def _continuous(
    e: JointEnvelope, T: float, p: float, v: float, a: float, pp: float, pv: float, pa: float
) -> bool:
    """The proposal is where a motion with |jerk| <= J goes from (p, v, a) in one period."""
    if not (math.isfinite(pp) and math.isfinite(pv) and math.isfinite(pa)):
        return False
    if abs(pa - a) > e.j * T + EPS:
        return False
    # the motion between the samples, not only the values they report: the slack below must not let a
    # source accelerate (or move) beyond the limits while reporting qdd = 0 (or qd = 0)
    if abs(pv - v) > e.a * T + EPS or abs(pp - p) > e.v * T + EPS:
        return False
    if abs(pv - v - (a + pa) * T / 2.0) > e.j * T * T / 2.0 + EPS:
        return False
    return abs(pp - p - v * T - (2.0 * a + pa) * T * T / 6.0) <= e.j * T**3 / 6.0 + EPS


def _track(
    e: JointEnvelope,
    T: float,
    lo: float,
    hi: float,
    p: float,
    v: float,
    a: float,
    pp: float,
    pv: float,
    pa: float,
) -> tuple[tuple[float, float, float], int]:
    """Towards the proposal within the bounds; else the stop (always safe from a safe state)."""
    if math.isfinite(pp) and math.isfinite(pv) and math.isfinite(pa):
        w = TRACK_BANDWIDTH
        want = pa + 2.0 * w * (pv - v) + w * w * (pp - p)
        an = _clip(want, max(-e.a, a - e.j * T), min(e.a, a + e.j * T))
        vn = v + (a + an) * T / 2.0
        if abs(vn) > e.v:  # hold the speed at its bound instead
            an = _clip(
                2.0 * (math.copysign(e.v, vn) - v) / T - a, max(-e.a, a - e.j * T), min(e.a, a + e.j * T)
            )
            vn = v + (a + an) * T / 2.0
        pn = p + v * T + (2.0 * a + an) * T * T / 6.0
        if safe(e, lo, hi, pn, vn, an):
            return (pn, vn, an), SHAPED
    return stop_sample(p, v, a, e.a, e.j, T), BRAKED


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x
