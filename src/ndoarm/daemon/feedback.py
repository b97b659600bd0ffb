"""Joint feedback: the newest reply per joint, whether it answers the previous cycle's command, its age,
and the physical consistency of consecutive replies (pure: frames and times come in as arguments).

A reply is *fresh* in cycle k when it was received (its bus timestamp) after the commands of cycle k-1
were handed to the bus, and the cycle's drain read the receive queue to its end. Torque is computed only
when every joint is fresh (docs/safety.md); otherwise the cycle sends zero torque and the reply ages
grow until ``max_missed_replies`` faults.

Each fresh reply is stamped with the instant its command was sent (``answered``, in periods): the
last command sent, which after skipped deadlines or a late cycle (clock pacing) is not the cycle
before the one reading it. The reply measured the arm when that command arrived, so the checks below
and q_ref_meas use the stamps, not the cycles that read the replies. The loop gives the instant:
cycle k's k in replies pacing (time advances T per cycle), the wall clock's periods since the timer
started in clock pacing.

Consistency (checked on each fresh reply against the joint's previous fresh one, dt = the stamps'
difference * T):
  |qd_k - qd_p| <= a_max * dt + tol_v
  |q_k - q_p|   <= max(|qd_k|, |qd_p|) * dt + a_max * dt^2 / 2 + tol_q
and the motion over the last MOTION_WINDOW fresh replies (b..k, intervals dt_j between them): the
replied velocity's trapezoidal integral must account for the position's change,
  |(q_k - q_b) - sum_j dt_j (qd_j + qd_{j-1}) / 2| <= tol_q + (t_k - t_b) tol_v + a_max sum_j dt_j^2 / 4
(a_max dt^2 / 4 bounds the trapezoid's error over an interval when |qdd| <= a_max): a velocity that is
wrong but steady passes every pair, not this.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from math import isfinite

from ndoarm.daemon.safety_config import SafetyConfig
from ndoarm.motor import JointReply

NEVER = 1 << 30
CONSISTENCY_WINDOW = 20  # cycles: replies further apart than this are not compared (CHOSEN)
MOTION_WINDOW = 50  # fresh replies: the velocity's integral is compared with the position over them (CHOSEN)


@dataclass(slots=True)
class FeedbackCounters:
    stale_replies: int = 0  # received before the previous cycle's command was sent
    truncated_drains: int = 0  # the drain hit its frame budget (a flood): nothing read that cycle trusted
    inconsistent: int = 0


class JointFeedback:
    def __init__(self, cfg: SafetyConfig, period: float) -> None:
        self.cfg = cfg
        self.T = period
        self.q = [math.nan, math.nan, math.nan]
        self.qd = [math.nan, math.nan, math.nan]
        self.ages = [NEVER, NEVER, NEVER]
        self.fresh = [False, False, False]
        self.have = [False, False, False]
        self.wall_last = [-math.inf, -math.inf, -math.inf]
        self.faults = [0, 0, 0]
        self.enabled: list[bool | None] = [None, None, None]
        self.temperature = [math.nan, math.nan, math.nan]
        self.sent_at = -math.inf  # bus-clock time just before the last cycle's commands were sent
        self.sent_k: float = -1.0  # and their instant in periods: what a fresh reply answers is stamped
        self.answered: list[float] = [-1.0, -1.0, -1.0]  # per joint: its newest fresh reply's stamp
        self.counters = FeedbackCounters()
        self.inconsistency: str | None = None  # this cycle's first failed consistency check
        self.jumped = [False, False, False]  # this cycle: a position step the consistency check refused
        self._jump = False
        self.offset = [0.0, 0.0, 0.0]  # rad added to each replied angle (the homing calibration)
        self._prev: list[tuple[int, float, float] | None] = [None, None, None]  # (k, q, qd)
        # per joint, the fresh replies of the motion window: (k, q, qd, velocity integral, sum dt^2)
        self._motion: list[deque[tuple[int, float, float, float, float]]] = [
            deque(maxlen=MOTION_WINDOW + 1) for _ in range(3)
        ]
        self._acc = cfg.feedback_accel_limit
        self._tol_v = cfg.feedback_velocity_tolerance
        self._tol_q = cfg.feedback_position_tolerance
        T = period  # per joint, the pair bounds' parts at a one-cycle gap: a, a T + tol_v, a T^2 / 2
        self._one = [(a, a * T + self._tol_v, 0.5 * a * T * T) for a in self._acc]

    # -- per frame ------------------------------------------------------------------------------------

    def on_reply(self, r: JointReply, stamp: float, wall: float) -> None:
        i, pos, vel, _, temp, fault, enabled, _ = r  # (one unpacking, not six field reads)
        self.q[i] = pos + self.offset[i]
        self.qd[i] = vel
        self.faults[i] = fault
        self.enabled[i] = enabled
        self.temperature[i] = temp
        self.have[i] = True
        if stamp < self.sent_at:
            self.counters.stale_replies += 1  # an answer to an older command, read late: never fresh
            return
        self.fresh[i] = True
        self.wall_last[i] = wall

    # -- per cycle ------------------------------------------------------------------------------------

    def end_read(self, k: int, truncated: bool) -> None:
        """Close cycle k's read: ages (in reading cycles), and the consistency of each fresh reply with
        the previous one by their stamps (the bounds inline, the message built only for a failure: this
        runs every cycle)."""
        if truncated:
            self.counters.truncated_drains += 1
            self.fresh = [False, False, False]
        self.inconsistency = None
        if self._jump:
            self.jumped = [False, False, False]
            self._jump = False
        fresh, ages, q, qd, prev, answered = self.fresh, self.ages, self.q, self.qd, self._prev, self.answered
        m = self.sent_k  # each fresh reply's stamp (module docstring)
        T, acc, tol_v, tol_q, one = self.T, self._acc, self._tol_v, self._tol_q, self._one
        for i in (0, 1, 2):
            if not fresh[i]:
                if ages[i] < NEVER:
                    ages[i] += 1
                continue
            ages[i] = 0
            answered[i] = m
            p = prev[i]
            qi, vi = q[i], qd[i]
            finite = isfinite(qi) and isfinite(vi)
            if p is not None and 0 < m - p[0] <= CONSISTENCY_WINDOW and finite:
                if m - p[0] == 1:  # the usual gap: the bounds' constant parts made once (same floats)
                    dt = T
                    a, v_lim, half = one[i]
                else:
                    dt = (m - p[0]) * T
                    a = acc[i]
                    v_lim = a * dt + tol_v
                    half = 0.5 * a * dt * dt
                av, ap = abs(vi), abs(p[2])
                q_lim = (ap if ap > av else av) * dt + half + tol_q  # max(|qd_k|, |qd_p|), NaN as max's
                if abs(vi - p[2]) > v_lim:
                    self._inconsistent(
                        f"implausible_feedback: joint {i} velocity {p[2]:+.3f} -> {vi:+.3f} rad/s in"
                        f" {dt * 1e3:g} ms (at most {v_lim:.3f} rad/s at {a:g} rad/s^2)"
                    )
                elif abs(qi - p[1]) > q_lim:
                    self.jumped[i] = self._jump = True
                    self._inconsistent(
                        f"implausible_feedback: joint {i} position {p[1]:+.4f} -> {qi:+.4f} rad in"
                        f" {dt * 1e3:g} ms (at most {q_lim:.4f} rad at the replied velocities)"
                    )
            prev[i] = (m, qi, vi)
            # the motion window (_check_motion), its usual case here: a full window, one more reply
            h = self._motion[i]
            if finite and len(h) == MOTION_WINDOW + 1:
                kp, _, vp, ip, sp = h[-1]
                if m > kp:
                    dt = (m - kp) * T
                    ik, sk = ip + 0.5 * (vp + vi) * dt, sp + dt * dt
                    h.append((m, qi, vi, ik, sk))  # drops the oldest
                    kb, qb, _, ib, sb = h[0]
                    lim = tol_q + (m - kb) * T * tol_v + 0.25 * acc[i] * (sk - sb)
                    if abs(qi - qb - (ik - ib)) > lim:
                        self._motion_failed(i, m, qi, ik, sk, h[0])
                    continue
            self._check_motion(i, m, qi, vi)

    def _check_motion(self, i: int, k: int, qi: float, vi: float) -> None:
        """The window's integral check (module docstring) for joint i's fresh reply of cycle k."""
        h = self._motion[i]
        if not (isfinite(qi) and isfinite(vi)):
            h.clear()
            return
        if not h:
            h.append((k, qi, vi, 0.0, 0.0))
            return
        kp, _, vp, ip, sp = h[-1]
        if k <= kp:  # a reply of an instant already in the window (a rig re-running one cycle): no motion
            return
        dt = (k - kp) * self.T
        ik, sk = ip + 0.5 * (vp + vi) * dt, sp + dt * dt
        h.append((k, qi, vi, ik, sk))  # drops the oldest once the window is full
        if len(h) <= MOTION_WINDOW:
            return
        kb, qb, _, ib, sb = h[0]
        lim = self._tol_q + (k - kb) * self.T * self._tol_v + 0.25 * self._acc[i] * (sk - sb)
        if abs(qi - qb - (ik - ib)) > lim:
            self._motion_failed(i, k, qi, ik, sk, h[0])

    def _motion_failed(
        self, i: int, k: int, qi: float, ik: float, sk: float, b: tuple[int, float, float, float, float]
    ) -> None:
        kb, qb, _, ib, sb = b
        span = (k - kb) * self.T
        moved, integral = qi - qb, ik - ib
        lim = self._tol_q + span * self._tol_v + 0.25 * self._acc[i] * (sk - sb)
        self._inconsistent(
            f"implausible_feedback: joint {i} velocity replies average {integral / span:+.3f} rad/s"
            f" over {span * 1e3:g} ms but its position moved {moved:+.4f} rad ({moved / span:+.3f}"
            f" rad/s; at most {lim:.4f} rad from the velocity's {integral:+.4f} rad)"
        )

    def _inconsistent(self, why: str) -> None:
        if self.inconsistency is None:  # the cycle's first
            self.counters.inconsistent += 1
            self.inconsistency = why

    def set_offset(self, i: int, offset: float) -> None:
        """A new calibration for joint i: its angles (and the consistency history) move with it."""
        d = offset - self.offset[i]
        self.offset[i] = offset
        self.q[i] += d
        p = self._prev[i]
        if p is not None:
            self._prev[i] = (p[0], p[1] + d, p[2])
        h = self._motion[i]
        for n, (k, q, v, ig, s2) in enumerate(h):
            h[n] = (k, q + d, v, ig, s2)

    def forget(self, i: int) -> None:
        """The motor's own zero moved (a set-zero frame): do not compare its next reply with the last."""
        self._prev[i] = None
        self._motion[i].clear()

    def commanded(self, stamp: float, k: float) -> None:
        """Commands are about to be sent, at instant k (in periods; module docstring): replies stamped
        before ``stamp`` answer older ones, and the fresh replies of the next read answer these."""
        self.sent_at = stamp
        self.sent_k = k
        self.fresh = [False, False, False]

    @property
    def all_fresh(self) -> bool:
        return self.fresh[0] and self.fresh[1] and self.fresh[2]

    def position(self) -> tuple[float, float, float]:
        return (self.q[0], self.q[1], self.q[2])

    def velocity(self) -> tuple[float, float, float]:
        return (self.qd[0], self.qd[1], self.qd[2])
