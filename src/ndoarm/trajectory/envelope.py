"""The motion envelope (pure; its governor is trajectory/governor.py): every reference that reaches the
controller, from any source (a trajectory with its approach, the appended or requested stop, a stream, a
homing move, the held pose), passes ``Governor.step``, which guarantees per joint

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
