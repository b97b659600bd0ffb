"""The governor (pure): the one path from a motion source to the controller, through the motion
envelope of trajectory/envelope.py (its guarantees and the stop profile are stated there)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from ndoarm.control.controllers import RefSample
from ndoarm.trajectory.envelope import EPS, Envelope, JointEnvelope, safe, safe_exact, stop_sample

TRACK_BANDWIDTH = 40.0  # rad/s: the tracking law's bandwidth when a proposal is shaped (CHOSEN: well
# below the loop's 3142 rad/s Nyquist rate, above the arm's closed-loop bandwidth so tracking lags little)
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
        # (the proposal, bounded) of the last step, when it passed every joint as held at rest: the same
        # proposal again gives the same reference (HOLD's every cycle; reset and shift clear it)
        self._rested: tuple[RefSample, list[bool]] | None = None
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
        self._rested = None
        for i in range(self.n):
            self.p[i], self.v[i], self.a[i] = float(q[i]), 0.0, 0.0
            e = self.env.joints[i]
            self.lo[i], self.hi[i] = min(e.lo, self.p[i]), max(e.hi, self.p[i])
        self.ref = self._sample()

    def shift(self, i: int, delta: float) -> None:
        """Joint i's angles moved by ``delta`` (a new calibration): the reference moves with them."""
        self._rested = None
        self.p[i] += delta

    def _sample(self) -> RefSample:
        p, v, a = self.p, self.v, self.a
        return RefSample(tuple(p), tuple(v), tuple(a))  # type: ignore[arg-type]

    def step(self, prop: RefSample, bounded: Sequence[bool]) -> RefSample:
        """The proposal through the envelope. ``_continuous`` and ``safe`` written out on locals (every
        cycle; tests/test_envelope.py checks the written-out decisions against the two functions)."""
        r = self._rested
        if r is not None and prop is r[0] and bounded == r[1]:
            return self.ref  # held at rest, and passed as such last cycle: the step would change nothing
        T = self.T
        any_shaped = any_braked = False
        rested = True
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
            held = rest and pp == p and pv == 0.0 and pa == 0.0 and v == 0.0 and a == 0.0
            rested = rested and held
            if held:  # held at rest (HOLD): continuous whatever the bounds; safe where it is inside
                if not lo - EPS <= pp <= hi + EPS:
                    mode = SHAPED
                    rested = False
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
        self._rested = (prop, list(bounded)) if rested else None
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
