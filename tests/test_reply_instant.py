"""Each reply is stamped with the cycle whose command it answers (issue 26, found in issue 25): after
skipped deadlines (clock pacing on a busy host) the reply read at cycle k answers the last cycle that
ran, kp < k - 1, and the next one answers k's. The consistency checks and q_ref_meas take the
replies' own instants, so a real arm moving fast through a hiccup is not faulted as implausible."""

from __future__ import annotations

from ndoarm.daemon.feedback import JointFeedback
from ndoarm.daemon.motion import Motion
from ndoarm.daemon.safety_config import SafetyConfig

from .support import joint_reply

T = 1e-3
V = 5.0  # rad/s, every joint: half the default velocity limit


def _cfg() -> SafetyConfig:
    return SafetyConfig(torque_limit=(10.0, 10.0, 10.0))


def _cycle(fb: JointFeedback, k: int, answers: int | None) -> str | None:
    """Cycle k: the replies read (answering cycle ``answers``'s command, the arm at that instant; None:
    no reply), the checks, then cycle k's commands leave."""
    if answers is not None:
        q = V * answers * T  # the true angle when that command arrived
        for i in range(3):
            fb.on_reply(joint_reply(i, q, V), stamp=k * T, wall=k * T)
    fb.end_read(k, False)
    why = fb.inconsistency
    fb.commanded(k * T + 0.5 * T, k)
    return why


def test_a_fast_joint_through_skipped_deadlines_is_consistent_by_its_replies_instants():
    fb = JointFeedback(_cfg(), T)
    for k in range(1, 80):  # every deadline kept: the reply read at k answers k - 1
        assert _cycle(fb, k, k - 1) is None, k
    # deadlines 80..85 skipped (no cycle ran, nothing sent: the motors go on with cycle 79's command)
    assert _cycle(fb, 86, 79) is None  # answers the last command sent, cycle 79's
    why = _cycle(fb, 87, 86)  # answers 86's: 7 ms of real motion since the reply before
    assert why is None, why
    for k in range(88, 140):
        assert _cycle(fb, k, k - 1) is None, k
    assert fb.answered == [138, 138, 138]


def test_a_position_jump_after_skipped_deadlines_is_still_refused():
    """The stamp widens the bounds by the real time between the replies, no more."""
    fb = JointFeedback(_cfg(), T)
    for k in range(1, 80):
        assert _cycle(fb, k, k - 1) is None
    assert _cycle(fb, 86, 79) is None
    q = V * 86 * T + 0.3  # beyond where 7 ms at V takes it, with the bound's 0.01 + a dt^2 / 2 = 0.13 rad
    for i in range(3):
        fb.on_reply(joint_reply(i, q, V), stamp=87 * T, wall=87 * T)
    fb.end_read(87, False)
    assert fb.inconsistency is not None and "position" in fb.inconsistency
    assert "in 7 ms" in fb.inconsistency, fb.inconsistency


def test_q_ref_meas_is_the_reference_of_the_answered_cycle_after_a_skip():
    m = Motion(T)
    for k in range(1, 80):
        m.governed(k, m.ref._replace(q=(float(k), float(k), float(k))))
    m.governed(86, m.ref._replace(q=(86.0, 86.0, 86.0)))
    m.measured([79, 79, 79])  # read at 86: the reply answers cycle 79, whose reference is kept
    assert m.ref_meas_q == [79.0, 79.0, 79.0]
    m.measured([86, 70, -1])  # 70: older than the history keeps; -1: no command answered yet
    assert m.ref_meas_q[0] == 86.0
    assert m.ref_meas_q[1] != m.ref_meas_q[1] and m.ref_meas_q[2] != m.ref_meas_q[2]  # NaN
