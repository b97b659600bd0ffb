"""The motion envelope (trajectory/envelope.py): the jerk-limited stop against a second computation, and
the governor's guarantee as a property: from random states inside the limits, random sources (hostile
jumps, streams that stop or coast at random instants, trajectories that start moving, steps to random
poses) never give a reference outside the governed range, nor one from which a stop at the acceleration
limit would leave the position limits, nor beyond the velocity, acceleration and jerk limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ndoarm.control.controllers import RefSample
from ndoarm.trajectory.envelope import (
    Envelope,
    JointEnvelope,
    safe,
    safe_exact,
    stop_extent,
    stop_sample,
)
from ndoarm.trajectory.governor import BRAKED, PASSED, Governor, _continuous, _track
from ndoarm.trajectory.validate import first_outside

T = 1e-3
LIM = (-3.0, 3.0)
V, A, J, MARGIN = 10.0, 50.0, 5000.0, 0.02


def env1(v: float = V, a: float = A, j: float = J) -> Envelope:
    return Envelope.from_limits([LIM], [v], [a], [j], MARGIN, T)


def ref1(p: float, v: float, a: float) -> RefSample:
    return RefSample((p,), (v,), (a,))  # type: ignore[arg-type]


@settings(max_examples=2000, deadline=None)
@given(
    v=st.floats(-10, 10, allow_nan=False),
    a=st.floats(-50, 50, allow_nan=False),
)
def test_the_stop_extent_is_the_sampled_stops_extremes(v: float, a: float) -> None:
    """Second way: sample the stop finely (stop_sample) and take its extremes."""
    lo, hi, vmax = stop_extent(v, a, A, J)
    ts = np.linspace(0.0, 0.5, 5001)
    samples = [stop_sample(0.0, v, a, A, J, float(t)) for t in ts]
    ps = [s[0] for s in samples]
    vs = [abs(s[1]) for s in samples]
    assert samples[-1][1:] == (0.0, 0.0)  # at rest within 0.5 s
    assert min(ps) >= lo - 1e-9 and max(ps) <= hi + 1e-9
    assert min(ps) <= lo + 1e-4 and max(ps) >= hi - 1e-4  # and they are reached (within a sample)
    assert max(vs) <= vmax + 1e-9 and max(vs) >= vmax - 1e-3
    assert all(abs(s[2]) <= A + 1e-9 for s in samples)
    # any stop with |a| <= A travels at least v^2 / 2A in the direction of v
    if v > 0:
        assert hi >= v * v / (2 * A) - 1e-12
    elif v < 0:
        assert lo <= -v * v / (2 * A) + 1e-12


@settings(max_examples=3000, deadline=None)
@given(
    p=st.floats(-3.0, 3.0, allow_nan=False),
    v=st.floats(-10, 10, allow_nan=False),
    a=st.floats(-50, 50, allow_nan=False),
)
def test_the_screen_never_passes_what_the_exact_extent_refuses(p: float, v: float, a: float) -> None:
    e = env1().joints[0]
    if safe(e, e.lo, e.hi, p, v, a):
        assert safe_exact(e, e.lo, e.hi, p, v, a), (p, v, a)


def _source(kind: int, rng: np.random.Generator, p0: float, n: int) -> list[tuple[float, float, float]]:
    """A proposal sequence of one of the kinds a motion source can produce, at its worst."""
    t = np.arange(1, n + 1) * T
    if kind == 0:  # hostile: jumps anywhere, any velocity and acceleration, NaN now and then
        out = [(rng.uniform(-4, 4), rng.uniform(-15, 15), rng.uniform(-80, 80)) for _ in range(n)]
        for k in rng.integers(0, n, 3):
            out[int(k)] = (math.nan, 0.0, 0.0)
        return out
    if kind == 1:  # a stream that heads for a limit at speed, then coasts on after a random instant
        speed = rng.uniform(-6, 6)
        stop_at = int(rng.integers(0, n))
        q = p0 + speed * t
        return [(float(q[k]), speed, 0.0) if k < stop_at else (float(q[stop_at]), 0.0, 0.0) for k in range(n)]
    if kind == 2:  # a trajectory that starts moving (a sine from a random phase, no approach)
        amp, w, ph = rng.uniform(0, 3), rng.uniform(0.5, 12), rng.uniform(0, 2 * math.pi)
        return [
            (
                p0 + amp * math.sin(w * x + ph),
                amp * w * math.cos(w * x + ph),
                -amp * w * w * math.sin(w * x + ph),
            )
            for x in t
        ]
    # a step to a random pose at rest (a homing move, a new hold)
    target = rng.uniform(-3.5, 3.5)
    return [(target, 0.0, 0.0)] * n


@settings(max_examples=10_000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.integers(0, 3),
    start=st.floats(LIM[0] + MARGIN, LIM[1] - MARGIN),
    limits=st.sampled_from([(V, A, J), (2.0, 20.0, 2000.0), (10.0, 200.0, 50_000.0)]),
)
def test_the_governor_keeps_every_reference_in_the_envelope(seed, kind, start, limits) -> None:
    vmax, amax, jmax = limits
    rng = np.random.default_rng(seed)
    e = env1(vmax, amax, jmax)
    g = Governor(e)
    g.reset((start,))
    lo, hi = LIM[0] + MARGIN, LIM[1] - MARGIN
    a_prev = 0.0
    for p, v, a in _source(kind, rng, start, 200):
        r = g.step(ref1(p, v, a), (True,))
        q, qd, qdd = r.q[0], r.qd[0], r.qdd[0]
        assert lo - 1e-9 <= q <= hi + 1e-9, (seed, kind, q)
        assert abs(qd) <= vmax + 1e-9 and abs(qdd) <= amax + 1e-9, (seed, kind, qd, qdd)
        assert abs(qdd - a_prev) <= jmax * T + 1e-9, (seed, kind)
        # a second computation of the stopping distance (any stop at |a| <= A): inside the range
        assert lo - 1e-9 <= q + math.copysign(qd * qd / (2 * amax), qd) <= hi + 1e-9, (seed, kind, q, qd)
        assert safe(e.joints[0], lo, hi, q, qd, qdd) or g.mode[0] == BRAKED
        a_prev = qdd


def test_a_feasible_trajectory_passes_unchanged() -> None:
    g = Governor(env1())
    g.reset((0.0,))
    for k in range(1, 3000):
        x = k * T
        p = ref1(0.5 * (1 - math.cos(x)), 0.5 * math.sin(x), 0.5 * math.cos(x))
        r = g.step(p, (True,))
        assert r == p and g.mode[0] == PASSED
    assert g.shaped == g.braked == 0


def test_a_stream_that_coasts_towards_a_limit_is_braked_inside_it() -> None:
    """Finding 2's shape: 2 rad/s towards +3.0, the source never stops."""
    g = Governor(env1())
    g.reset((2.8,))
    p = 2.8
    v = 0.0
    qs = []
    for _k in range(1000):
        v = min(2.0, v + 20 * T)
        p += v * T
        r = g.step(ref1(p, v, 0.0), (True,))
        qs.append(r.q[0])
    assert max(qs) <= 3.0 - MARGIN + 1e-9
    assert g.ref.qd[0] == 0.0 and g.ref.qdd[0] == 0.0  # at rest at the edge, not coasting
    assert g.braked > 0


def test_an_unbounded_joint_has_no_position_limit_but_keeps_its_rates() -> None:
    g = Governor(env1())
    g.reset((5.0,))  # an unhomed joint far outside the limits
    r = g.step(ref1(5.0, 0.0, 0.0), (False,))
    assert r.q[0] == 5.0
    for _ in range(200):
        r = g.step(ref1(9.0, 0.0, 0.0), (False,))  # a jump: shaped, within the rates
        assert abs(r.qdd[0]) <= A + 1e-9
    assert r.q[0] > 5.0


def test_a_reset_inside_the_margin_holds_there_and_the_range_shrinks_back() -> None:
    g = Governor(env1())
    g.reset((2.99,))  # inside the margin (limit 3.0, governed 2.98)
    assert g.step(ref1(2.99, 0.0, 0.0), (True,)).q[0] == 2.99  # holding where it is is allowed
    for _ in range(2000):
        r = g.step(ref1(2.0, 0.0, 0.0), (True,))
    assert abs(r.q[0] - 2.0) < 1e-6
    for _ in range(2000):
        r = g.step(ref1(2.995, 0.0, 0.0), (True,))
    assert r.q[0] <= 2.98 + 1e-9  # it came in: the governed range again


def test_the_plan_check_is_the_governors() -> None:
    """first_outside refuses what the governor would change and passes what it would not."""
    e = Envelope.from_limits([LIM] * 3, [V] * 3, [A] * 3, [J] * 3, MARGIN, T)
    t = np.arange(0, 2000) * T
    q = np.stack([0.5 * (1 - np.cos(t))] * 3, axis=1)
    qd = np.stack([0.5 * np.sin(t)] * 3, axis=1)
    qdd = np.stack([0.5 * np.cos(t)] * 3, axis=1)
    assert first_outside(e, q, qd, qdd) is None
    assert first_outside(e, q, qd, qdd, start=(0.0, 0.0, 0.0)) is None  # from rest: 500 rad/s^3
    assert first_outside(e, q, qd, qdd, start=(0.1, 0.0, 0.0))[:2] == (0, 0)  # not from where it is
    jump = q.copy()
    jump[700, 1] += 0.01
    assert first_outside(e, jump, qd, qdd)[:2] == (700, 1)
    fast = q.copy() * 0 + 2.9
    fqd = qd * 0 + 2.0
    bad = first_outside(e, fast, fqd, qdd * 0)
    assert bad is not None and bad[1] == 0


@pytest.mark.parametrize("n", [1, 3])
def test_governor_sizes(n: int) -> None:
    e = Envelope.from_limits([LIM] * n, [V] * n, [A] * n, [J] * n, MARGIN, T)
    g = Governor(e)
    g.reset([0.1] * n)
    assert g.ref.q == (0.1,) * n
    assert isinstance(e.joints[0], JointEnvelope)


@pytest.mark.parametrize(("amax", "reported"), [(1.0, 0.0), (50.0, 50.0)])
def test_a_source_cannot_accelerate_beyond_the_limit_through_the_continuity_slack(amax, reported) -> None:
    """Review: each cycle's velocity slip (J T^2 / 2) was unchecked against A, so a source could speed up
    while reporting qdd = 0 (A = 1: 2.5 rad/s^2 of real acceleration), or reach 52.5 rad/s^2 at A = 50."""
    g = Governor(env1(a=amax))
    g.reset((0.0,))
    p = v = 0.0
    g.p[0], g.v[0], g.a[0] = p, v, reported
    vs = []
    for _ in range(150):
        p += v * T + reported * T * T / 2  # exact for the reported qdd ...
        v += reported * T + 0.999 * J * T * T / 2  # ... but the velocity slips ahead, within the slack
        r = g.step(ref1(p, v, reported), (True,))
        vs.append(r.qd[0])
    acc = np.diff(vs) / T  # the real acceleration of the reference
    assert acc.max() <= amax + 1e-6, acc.max()


def test_a_joint_homed_while_enabled_is_not_frozen_inside_the_margin() -> None:
    """Review: after homing shifted a joint into the margin, its range (set at reset) froze it: every
    proposal was braked, moves inward too."""
    e = Envelope.from_limits([(-1.0, 1.0)], [V], [A], [J], 0.1, T)
    g = Governor(e)
    g.reset((0.3,))
    g.step(ref1(0.3, 0.0, 0.0), (False,))  # seeking its stop: limits do not apply
    g.shift(0, 0.68)  # homed: its angles moved by +0.68 (0.98, inside the 0.1 margin)
    r = g.step(ref1(0.98, 0.0, 0.0), (True,))
    assert r.q[0] == 0.98
    for _ in range(2000):
        r = g.step(ref1(0.5, 0.0, 0.0), (True,))
    assert abs(r.q[0] - 0.5) < 1e-6


class _ComposedGovernor(Governor):
    """The governor's step composed of ``_continuous``, ``safe`` and ``_track`` (as it was before
    ``step`` wrote them out on locals, issue 25 item 4): the written-out step must decide the same."""

    def step(self, prop: RefSample, bounded) -> RefSample:
        for i in range(self.n):
            e = self.env.joints[i]
            p, v, a = self.p[i], self.v[i], self.a[i]
            if bounded[i] and not self.was_bounded[i]:
                self.lo[i], self.hi[i] = min(e.lo, p), max(e.hi, p)
            self.was_bounded[i] = bounded[i]
            lo, hi = (self.lo[i], self.hi[i]) if bounded[i] else (-math.inf, math.inf)
            pp, pv, pa = prop.q[i], prop.qd[i], prop.qdd[i]
            if _continuous(e, self.T, p, v, a, pp, pv, pa) and safe(e, lo, hi, pp, pv, pa):
                out, mode = (pp, pv, pa), PASSED
            else:
                out, mode = _track(e, self.T, lo, hi, p, v, a, pp, pv, pa)
            self.p[i], self.v[i], self.a[i] = out
            self.mode[i] = mode
            if bounded[i]:
                self.lo[i] = min(e.lo, max(self.lo[i], out[0]))
                self.hi[i] = max(e.hi, min(self.hi[i], out[0]))
        self.ref = self._sample()
        return self.ref


def _feasible(
    rng: np.random.Generator, p0: float, n: int, j: JointEnvelope
) -> list[tuple[float, float, float]]:
    """A motion within the rate limits (continuous: it passes) that accelerates towards a position limit
    until the stop from it no longer fits (then the governor brakes it)."""
    sign, frac = (1.0 if rng.random() < 0.5 else -1.0), rng.uniform(0.3, 1.0)
    p, v, a = p0, 0.0, 0.0
    out = []
    for _ in range(n):
        at = 0.0 if abs(v) > 0.8 * j.v else sign * frac * j.a
        an = min(max(at, a - j.j * T), a + j.j * T)
        p, v, a = p + v * T + (2.0 * a + an) * T * T / 6.0, v + (a + an) * T / 2.0, an
        out.append((p, v, a))
    return out


@pytest.mark.parametrize("seed", range(40))
def test_the_written_out_step_decides_as_continuous_safe_and_track(seed: int) -> None:
    print(f"seed {seed}")
    rng = np.random.default_rng(seed)
    e = Envelope.from_limits(
        [LIM, (-1.0, 2.0), (-2.5, 0.5)], [V, 2.0, 10.0], [A, 20.0, 200.0], [J, 2000.0, 50_000.0], MARGIN, T
    )
    fast, composed = Governor(e), _ComposedGovernor(e)
    start = [rng.uniform(j.lo - MARGIN, j.hi + MARGIN) for j in e.joints]  # inside the margin too
    fast.reset(start)
    composed.reset(start)
    kinds = [int(rng.integers(0, 7)) for _ in range(3)]
    srcs = [
        _source(kinds[i], rng, start[i], 600)
        if kinds[i] < 4
        else _feasible(rng, start[i], 600, e.joints[i])
        if kinds[i] < 6
        else [(start[i], 0.0, 0.0)] * 300 + [(start[i] + 1e-4, 0.0, 0.0)] * 300  # held, then a step
        for i in range(3)
    ]
    for k in range(600):
        now = [srcs[i][k] for i in range(3)]
        if k % 50 == 25:  # a hostile source proposes the governor's own reference: passes, moving or not
            now = [now[i] if kinds[i] >= 4 else (fast.p[i], fast.v[i], fast.a[i]) for i in range(3)]
        prop = RefSample(*(tuple(now[i][c] for i in range(3)) for c in range(3)))  # type: ignore[arg-type]
        bounded = [bool(rng.random() > 0.05) for _ in range(3)]
        got, want = fast.step(prop, bounded), composed.step(prop, bounded)
        assert got == want or repr(got) == repr(want), (seed, k)  # NaN never reaches a reference
        assert fast.mode == composed.mode and fast.lo == composed.lo and fast.hi == composed.hi


def test_a_held_proposal_repeated_gives_what_the_full_step_gives() -> None:
    """HOLD proposes the same sample every cycle, and the governor answers a repeat of a proposal it
    passed at rest without stepping again. The memo must change nothing: a governor whose memo is
    cleared every cycle (so it always steps) gives the same references, modes, ranges and counters,
    also from a reset inside the margin (the widened range), through a bounds change and after a shift."""
    lims = [(-3.0, 3.0), (-1.0, 1.0), (-2.0, 2.0)]
    env = Envelope.from_limits(lims, [V] * 3, [A] * 3, [J] * 3, MARGIN, T)
    memo, full = Governor(env), Governor(env)

    def both(prop: RefSample, bounded: list[bool]) -> None:
        full._rested = None
        a, b = memo.step(prop, bounded), full.step(prop, bounded)
        assert a == b and memo.mode == full.mode and (memo.lo, memo.hi) == (full.lo, full.hi)
        assert (memo.shaped, memo.braked, memo.was_bounded) == (full.shaped, full.braked, full.was_bounded)

    for g in (memo, full):
        g.reset((2.99, 0.5, -1.995))  # joints 0 and 2 inside the margin: widened ranges
    held = RefSample((2.99, 0.5, -1.995), (0.0,) * 3, (0.0,) * 3)  # type: ignore[arg-type]
    for bounded in ([True] * 3, [True] * 3, [False, True, True], [False, True, True], [True] * 3):
        both(held, bounded)
    assert memo._rested is not None  # the memo was in use
    for g in (memo, full):
        g.shift(1, 0.1)
    for _ in range(3):
        both(held, [True] * 3)  # the shifted joint is pulled back to the held pose: shaped, then held
    outside = RefSample((3.5, 0.5, -1.995), (0.0,) * 3, (0.0,) * 3)  # type: ignore[arg-type]
    for _ in range(3):
        both(outside, [True] * 3)  # a held pose outside the range is shaped every cycle, never memoized
    assert memo._rested is None
    for g in (memo, full):
        g.reset((2.9, 0.5, -1.995))
        g.shift(0, 0.5)  # a calibration moves joint 0's reference to 3.4, outside its range, at rest
    there = RefSample((memo.p[0], 0.5, -1.995), (0.0,) * 3, (0.0,) * 3)  # type: ignore[arg-type]
    for _ in range(3):
        both(there, [True] * 3)  # held where it is, outside: shaped back in, every cycle
