"""Each reply is stamped with the instant its command was sent (issue 26, found in issue 25): after
skipped deadlines or a late cycle (clock pacing on a busy host) the reply read at cycle k answers the
last command sent, not cycle k-1's. The consistency checks and q_ref_meas take the replies' own
instants, so a real arm moving fast through a hiccup is not faulted as implausible."""

from __future__ import annotations

from ndoarm.daemon.feedback import JointFeedback
from ndoarm.daemon.motion import Motion
from ndoarm.daemon.safety_config import SafetyConfig
from ndoarm.daemon.timing import PeriodicTimer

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


def _run(fb: JointFeedback, schedule: list[tuple[int, float]]) -> str | None:
    """Cycles (k, the instant in periods its commands leave); each reply measures the arm (every joint
    at V) when the command it answers left. The first inconsistency, or None."""
    sent = None
    for k, at in schedule:
        if sent is not None:
            for i in range(3):
                fb.on_reply(joint_reply(i, V * sent * T, V), stamp=at * T - 1e-6, wall=at * T)
        fb.end_read(k, False)
        if fb.inconsistency:
            return f"cycle {k}: {fb.inconsistency}"
        fb.commanded(at * T, at)
        sent = at
    return None


def test_a_cycle_that_ran_late_is_stamped_when_its_command_left():
    """Review finding: a stamp of the cycle's index assumed cycle kp's command left at kp T. A cycle that
    wakes late (the process preempted in its sleep) sends at (kp + n) T, and the timer then skips to
    kp + n at once: the index stamps gave 1 ms for 8 ms of motion (a false fault), then 6 ms for two
    commands 20 us apart (a bound 6x too loose)."""
    on_time = [(k, k + 0.05) for k in range(1, 80)]
    late = [(80, 86.95), (86, 86.97), (87, 87.05), (88, 88.05)]
    assert _run(JointFeedback(_cfg(), T), on_time + late) is None
    # and the bound after the late cycle is the real 20 us: a jump that 6 ms would allow is refused
    fb = JointFeedback(_cfg(), T)
    assert _run(fb, on_time + late[:2]) is None  # cycle 86 read the reply to 80's command (at 86.95)
    for i in range(3):  # cycle 87 reads the reply to 86's command, sent at 86.97: 0.05 rad off
        fb.on_reply(joint_reply(i, V * 86.97 * T + 0.05, V), stamp=87.05 * T - 1e-6, wall=87.05 * T)
    fb.end_read(87, False)
    assert fb.inconsistency is not None and "position" in fb.inconsistency, fb.inconsistency
    assert fb.answered == [86.97, 86.97, 86.97]


def test_q_ref_meas_of_a_command_sent_late_is_nan_and_of_one_sent_in_its_period_is_that_cycles():
    m = Motion(T)
    for k in range(1, 81):
        m.governed(k, m.ref._replace(q=(float(k), float(k), float(k))))
    m.measured([80.3, 80.97, 86.95])  # cycle 80's command: in its period twice; 7 periods late once
    assert m.ref_meas_q[:2] == [80.0, 80.0] and m.ref_meas_q[2] != m.ref_meas_q[2]


def test_the_timer_gives_the_instant_in_periods_and_k_before_it_starts():
    t = PeriodicTimer(1e-3)
    assert t.instant(7) == 7.0
    t.start(now_ns=1)
    assert t.instant(0) > 0.0
