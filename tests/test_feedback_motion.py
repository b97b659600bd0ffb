"""The replied velocity must agree with the motion of the replied position (daemon/feedback.py, the
integral check): a velocity that is wrong but steady passes the check of consecutive replies, and the
controller would act on it (found by review, 14 Dec). Pure: replies and times come in as arguments."""

from __future__ import annotations

import numpy as np
import pytest

from ndoarm.daemon.feedback import MOTION_WINDOW, JointFeedback

from .support import SAFETY_CFG as CFG
from .support import feed_replies as _feed

T = 1e-3


def _first_refusal(fb: JointFeedback, qs, vs, ks=None) -> tuple[int, str] | None:
    for n, (q, v) in enumerate(zip(qs, vs, strict=True)):
        k = n if ks is None else ks[n]
        why = _feed(fb, k, (0.0, q, 0.0), (0.0, v, 0.0))
        if why is not None:
            return k, why
    return None


def test_a_steady_velocity_the_position_does_not_follow_is_refused():
    # the velocity climbs to 3 rad/s within the per-cycle bound (5.5 rad/s a cycle) and stays there,
    # while the position does not move: each pair of replies is plausible, their sum is not
    n = 200
    vs = np.minimum(3.0, 0.5 * np.arange(n))
    got = _first_refusal(JointFeedback(CFG, T), np.zeros(n), vs)
    assert got is not None, "a joint replying 3 rad/s without moving was trusted for 200 ms"
    k, why = got
    assert k == MOTION_WINDOW, k  # the first cycle the window spans, not later
    assert why.startswith("implausible_feedback: joint 1 velocity replies average +2.8"), why
    assert "but its position moved +0.0000 rad" in why, why


@pytest.mark.parametrize("bias", [2.5, -2.5])
def test_a_velocity_biased_against_real_motion_is_refused(bias):
    t = np.arange(400) * T
    q = 0.8 * np.sin(6.0 * t)  # up to 4.8 rad/s and 29 rad/s^2
    got = _first_refusal(JointFeedback(CFG, T), q, 4.8 * np.cos(6.0 * t) + bias)
    assert got is not None and got[0] == MOTION_WINDOW, got


def _worst_motion(rng: np.random.Generator, n: int, a_max: float) -> tuple[np.ndarray, np.ndarray]:
    """A joint accelerating at +-a_max, switching at random instants 10x a cycle apart on average (10 kHz
    integration): the motion the bound is written for, at its limit."""
    sub = 10
    acc = np.repeat(rng.choice([-a_max, a_max], size=n * sub // 5), 5)[: n * sub]
    v = np.concatenate([[0.0], np.cumsum(acc) * T / sub])
    q = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1])) * T / sub])
    return q[::sub][:n], v[::sub][:n]


@pytest.mark.parametrize("seed", range(6))
def test_motion_at_the_acceleration_bound_with_noisy_replies_is_trusted(seed):
    rng = np.random.default_rng(seed)
    a = 0.999 * CFG.feedback_accel_limit[1]
    q, v = _worst_motion(rng, 600, a)
    tol_v, tol_q = CFG.feedback_velocity_tolerance, CFG.feedback_position_tolerance
    # the worst noise the tolerances allow, in the sign that hurts most: the whole window's velocity
    # high by tol_v, the position low by tol_q at its end
    vs = v + 0.999 * tol_v * rng.choice([-1.0, 1.0]) * np.ones_like(v)
    qs = q + 0.4999 * tol_q * rng.choice([-1.0, 1.0], size=q.size)
    assert _first_refusal(JointFeedback(CFG, T), qs, vs) is None


def test_the_window_spans_missed_replies_and_widens_over_a_gap():
    fb = JointFeedback(CFG, T)
    ks = [*range(30), *range(32, 100, 2)]  # every other reply missed from cycle 30 on
    n = len(ks)
    got = _first_refusal(fb, np.zeros(n), np.full(n, 3.0), ks)  # 3 rad/s from the start: pairs agree
    assert got is not None and got[0] == ks[MOTION_WINDOW], got  # the window: 50 replies, 70 cycles
    # 31 cycles unseen (past the pairs' window of 20): the arm moved 0.2 rad at up to 5000 rad/s^2; the
    # bound widens by a dt^2 / 4 over the gap, so what it did then is not held against it
    fb = JointFeedback(CFG, T)
    assert _first_refusal(fb, [0.0] * 10, [0.0] * 10) is None
    ks = list(range(40, 40 + 2 * MOTION_WINDOW))
    assert _first_refusal(fb, 0.2 + 1e-3 * np.arange(len(ks)), np.ones(len(ks)), ks) is None


def test_a_new_zero_or_calibration_moves_the_window_with_it():
    fb = JointFeedback(CFG, T)
    assert _first_refusal(fb, [0.0] * 30, [0.0] * 30) is None
    fb.set_offset(1, 0.5)  # the homing calibration: replies +0.5 rad from now, history with them
    assert _first_refusal(fb, [0.0] * 60, [0.0] * 60, range(30, 90)) is None
    fb.forget(1)  # the motor's own zero moved: its next reply starts a new history
    assert _first_refusal(fb, [0.3] * 60, [0.0] * 60, range(90, 150)) is None


def test_replies_read_again_at_one_cycle_cannot_raise():
    """Issue 25 item 3: a rig calling the cycle again and again at one k filled the window with replies
    of one instant, and the check divided by a span of 0 (ZeroDivisionError in the loop). A check in the
    loop must not be able to raise: replies of an instant already seen add nothing to the window."""
    fb = JointFeedback(CFG, T)
    for n in range(3 * MOTION_WINDOW):  # the plant moves on between the reads; the cycle does not
        _feed(fb, 7, (0.0, 0.1 + 0.02 * n, 0.0), (0.0, 0.0, 0.0))  # may be refused; must not raise
    # and the window goes on from there as usual
    fb = JointFeedback(CFG, T)
    for _ in range(3 * MOTION_WINDOW):
        assert _feed(fb, 7, (0.0, 0.1, 0.0), (0.0, 0.0, 0.0)) is None
    qs = np.full(MOTION_WINDOW + 10, 0.1)
    assert _first_refusal(fb, qs, np.zeros(len(qs)), ks=list(range(8, 8 + len(qs)))) is None


@pytest.mark.parametrize("bias", [2.5, -2.5])
def test_a_velocity_that_goes_wrong_once_the_window_is_full_is_refused(bias):
    """The window's usual case (full, one more reply: written out in end_read) judges as its first."""
    n = 3 * MOTION_WINDOW
    t = np.arange(n) * T
    v = 2.0 * np.cos(3.0 * t)
    v[2 * MOTION_WINDOW :] += bias  # wrong from here on, by less than a cycle's bound
    got = _first_refusal(JointFeedback(CFG, T), (2.0 / 3.0) * np.sin(3.0 * t), v)
    assert got is not None, "a velocity 2.5 rad/s off for 50 ms was trusted"
    k, why = got
    assert 2 * MOTION_WINDOW < k <= 3 * MOTION_WINDOW, k
    assert why.startswith("implausible_feedback: joint 1 velocity replies average"), why
    assert "from the velocity's" in why, why
