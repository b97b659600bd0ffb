"""The reference the controller tracks: the held position, a pre-sampled plan (approach + trajectory), or
the smooth stop (a quintic to rest). Pure: the loop passes the cycle index and gets the sample back, with
the state it should move to when a plan or a stop has ended."""

from __future__ import annotations

import math

from ndoarm.control.controllers import RefSample
from ndoarm.control.model import Vec3
from ndoarm.trajectory import Sampled, eval_quintic, stop_quintic

NAN3: Vec3 = (math.nan, math.nan, math.nan)
ZERO3: Vec3 = (0.0, 0.0, 0.0)


REF_HISTORY = 8  # CHOSEN: cycles of references kept for q_ref_meas; an older reply's q_ref_meas is NaN


class Motion:
    def __init__(self, period: float) -> None:
        self.T = period
        self.hold_q: Vec3 = NAN3
        self.plan: Sampled | None = None
        self.plan_name = ""
        self.plan_k0 = 0
        self.approach_n = 0
        self.stop: tuple[tuple[float, ...], ...] | None = None
        self.stop_k0 = 0
        self.stop_n = 0
        self.ref: RefSample = RefSample(NAN3, ZERO3, ZERO3)
        self._held: RefSample | None = None  # the sample of hold_q at rest (reference's, kept)
        # the governed reference of the last REF_HISTORY cycles (cycle number, q), for q_ref_meas
        self._hist_k = [-1] * REF_HISTORY
        self._hist_q: list[Vec3] = [NAN3] * REF_HISTORY
        self.ref_meas_q = [math.nan, math.nan, math.nan]  # per joint: the reference at its reply's instant

    def governed(self, k: int, ref: RefSample) -> None:
        """Cycle k's reference, as the governor passed it: in force, and kept for the replies that will
        measure this instant."""
        self.ref = ref
        i = k % REF_HISTORY
        self._hist_k[i], self._hist_q[i] = k, ref.q

    def measured(self, answered: list[float]) -> None:
        """After a read: each joint's newest reply measured the arm at instant ``answered[j]`` (in
        periods; daemon/feedback.py stamps it), so its reference is the one of the cycle of that instant
        (NaN where that cycle did not run or set none, e.g. a cycle that ran late, or it is older than
        REF_HISTORY cycles)."""
        hk, hq, out, n = self._hist_k, self._hist_q, self.ref_meas_q, REF_HISTORY
        m = int(answered[0])  # per joint j: the cycle of answered[j] (-1: none), its row m % REF_HISTORY
        out[0] = hq[m % n][0] if hk[m % n] == m else math.nan
        m = int(answered[1])
        out[1] = hq[m % n][1] if hk[m % n] == m else math.nan
        m = int(answered[2])
        out[2] = hq[m % n][2] if hk[m % n] == m else math.nan

    def hold(self, q: Vec3, k: int | None = None) -> None:
        """Hold q from here. ``k``: enabled at cycle k, so the hold is the reference in force from this
        cycle on (no reference was before it)."""
        self.hold_q = q
        self.plan = None
        self.stop = None
        if k is not None:
            self.governed(k, RefSample(q, ZERO3, ZERO3))

    def clear(self) -> None:
        self.plan = None
        self.stop = None

    def run(self, plan: Sampled, approach_n: int, name: str, k: int) -> None:
        self.plan, self.approach_n, self.plan_name, self.plan_k0 = plan, approach_n, name, k
        self.stop = None

    def begin_stop(self, k: int, duration: float) -> float:
        """A quintic from the current reference (q, qd, qdd) to rest over ``duration``, ending where a
        constant deceleration would have stopped. Returns its length in seconds."""
        r = self.ref
        self.stop = tuple(stop_quintic(r.q[j], r.qd[j], r.qdd[j], duration) for j in range(3))
        self.stop_k0 = k
        self.stop_n = round(duration / self.T)
        self.plan = None
        return self.stop_n * self.T

    def reference(self, k: int) -> tuple[RefSample, str]:
        """The sample for cycle k, and "" or the event that ended a plan ("trajectory finished") or a stop
        ("stopped"); after either the reference holds the end point at rest."""
        event = ""
        if self.plan is not None:
            i = k - self.plan_k0
            if i >= self.plan.n - 1:
                self.hold_q = self.plan.at(self.plan.n - 1).q
                self.plan = None
                event = "trajectory finished"
            else:
                self.ref = self.plan.at(i)
                return self.ref, event
        elif self.stop is not None:
            i = k - self.stop_k0
            if i >= self.stop_n:
                t_end = self.stop_n * self.T
                end = [float(eval_quintic(c, t_end)[0]) for c in self.stop]
                self.hold_q = (end[0], end[1], end[2])
                self.stop = None
                event = "stopped"
            else:
                t = i * self.T
                v = [eval_quintic(c, t) for c in self.stop]
                self.ref = RefSample(
                    (float(v[0][0]), float(v[1][0]), float(v[2][0])),
                    (float(v[0][1]), float(v[1][1]), float(v[2][1])),
                    (float(v[0][2]), float(v[1][2]), float(v[2][2])),
                )
                return self.ref, event
        h = self._held
        if h is None or h.q is not self.hold_q:  # the held pose's sample, made once per pose
            h = self._held = RefSample(self.hold_q, ZERO3, ZERO3)
        self.ref = h
        return h, event
