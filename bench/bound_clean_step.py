"""An information bound, not a timing benchmark: how well can ANY estimator know paper-sim's joint-2
clean step (docs/controller.md 5.5) from quantized replies, a given time after it?

Idealised on purpose, so the bound is optimistic: one joint (M22 at the step's pose), the exact model,
a disturbance that is constant after the step, the torque known, and the replies rounded to the
motor's LSB (AK80-9 MIT mode, as in the sampled mode). The closed loop is mimicked by a torque that
cancels an estimate approaching the step at the observer's bandwidth (two stages, 8f). For each
window, a linear programme finds the interval of disturbances consistent with every reply of the
window (set membership: the bounded quantization error, nothing statistical): no estimator can be
sure of more. It is run for random cell phases and reported as its median and worst width, and the
share of phases whose interval midpoint stays in the clean step's 5 % band from 40 ms on, with the
step instant known, or only known within +-5 ms (the union over those instants).

It also prints what one of those programmes costs (scipy's HiGHS), against the loop's 1 ms period.

Usage: bound_clean_step.py [PHASES] (default 30). About 2 s per phase.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.optimize import linprog

from ndoarm.control.model import consts, mass_times, terms
from ndoarm.offline.scenario import load_setup

T = 1e-3
PRE = 10  # samples before the step in the window searched for an unknown step instant
JUDGED_FROM_MS = 40  # the clean step's settling target (issue 12)
WINDOWS_MS = [20, 30, *range(40, 120, 5), *range(120, 301, 30)]


def replies(m22: float, d: float, w: float, lsb: tuple[float, float], v0: float, q0: float, n: int):
    """Quantized (q, qd) replies and the known torque u beyond the model, PRE samples before the step
    and n after; u cancels a two-stage estimate of d at bandwidth w (8f)."""
    a1 = 1.0 - np.exp(-w * T)
    q, v, d1, d2 = q0, v0, 0.0, 0.0
    qs, vs, us = [], [], []
    for k in range(-PRE, n):
        dk = d if k >= 0 else 0.0
        qs.append(q)
        vs.append(v)
        us.append(-d2)
        acc = (dk - d2) / m22
        q, v = q + T * v + 0.5 * T * T * acc, v + T * acc
        d1 += a1 * (dk - d1)
        d2 += a1 * (d1 - d2)
    qm = np.round(np.array(qs) / lsb[0]) * lsb[0]
    vm = np.round(np.array(vs) / lsb[1]) * lsb[1]
    return qm, vm, np.array(us)


def feasible(qm, vm, u, m22: float, lsb: tuple[float, float], i0: int, n: int) -> tuple[float, float] | None:
    """The interval of constant d (from sample i0 on) consistent with replies i0..n-1, or None."""
    m = n - i0
    acc = u[i0:n] / m22
    v_known = np.concatenate([[0.0], np.cumsum(T * acc)[:-1]])
    q_known = np.concatenate([[0.0], np.cumsum(T * v_known[:-1] + 0.5 * T * T * acc[:-1])])
    t = np.arange(m) * T
    aq = np.stack([np.ones(m), t, 0.5 * t**2 / m22], 1)  # unknowns: q(i0), qd(i0), d
    av = np.stack([np.zeros(m), np.ones(m), t / m22], 1)
    hq, hv = lsb[0] / 2, lsb[1] / 2
    a_ub = np.vstack([aq, -aq, av, -av])
    b_ub = np.concatenate(
        [
            qm[i0:n] + hq - q_known,
            -(qm[i0:n] - hq - q_known),
            vm[i0:n] + hv - v_known,
            -(vm[i0:n] - hv - v_known),
        ]
    )
    ends = []
    for c in (1.0, -1.0):
        r = linprog([0.0, 0.0, c], A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * 3, method="highs")
        if r.status != 0:
            return None
        ends.append(c * r.fun)
    return ends[0], ends[1]


def main() -> None:
    phases = int(sys.argv[1]) if len(sys.argv) > 1 else 30
    s = load_setup("paper-sim", "sampled")
    sc = s.scenario
    j = 1
    d, w = sc.clean_step_torque[j], s.controller.observer_bandwidth[j]
    q_step = np.sin(sc.clean_step_time)  # q_d = sin t (the scenario's reference)
    m22 = mass_times(terms(consts(s.arm), q_step, q_step), (0.0, 1.0, 0.0))[1]
    motor = s.motors[j]
    lsb = (motor.position.lsb, motor.velocity.lsb)
    band = 0.05 * abs(d)
    v_ref = float(np.cos(sc.clean_step_time))
    print(
        f"joint 2: step {d} N m, band +-{band:.2f} N m, M22 {m22:.3f} kg m^2,",
        f"LSB {lsb[0]:.2e} rad, {lsb[1]:.4f} rad/s",
    )
    rng = np.random.default_rng(1)
    widths: dict[int, list[float]] = {}
    known = unknown = 0
    lp_s: list[float] = []  # wall time of one linear programme over the 40 ms window
    for _ in range(phases):
        qm, vm, u = replies(
            m22, d, w, lsb, v_ref + rng.uniform(-0.02, 0.02), rng.uniform(0, 1), WINDOWS_MS[-1]
        )
        ok_known = ok_unknown = True
        for n in WINDOWS_MS:
            t0 = time.perf_counter()
            lo, hi = feasible(qm, vm, u, m22, lsb, PRE, PRE + n) or (np.nan, np.nan)
            if n == JUDGED_FROM_MS:
                lp_s.append((time.perf_counter() - t0) / 2)
            widths.setdefault(n, []).append(hi - lo)
            if n < JUDGED_FROM_MS:
                continue
            ok_known &= abs(0.5 * (lo + hi) - d) <= band
            # the union over step instants within +-5 ms; PRE's interval is the one just found
            others = (
                feasible(qm, vm, u, m22, lsb, k0, PRE + n) for k0 in range(PRE - 5, PRE + 6) if k0 != PRE
            )
            ivs = [x for x in (*others, (lo, hi)) if x is not None and not np.isnan(x[0])]
            mid = 0.5 * (min(x[0] for x in ivs) + max(x[1] for x in ivs))
            ok_unknown &= abs(mid - d) <= band
        known += ok_known
        unknown += ok_unknown
    for n in (20, 30, 40, 60, 90, 120):
        if n in widths:
            wd = np.array(widths[n])
            print(
                f"{n:4d} ms after the step: consistent interval median {np.median(wd):.3f},",
                f"worst {wd.max():.3f} N m",
            )
    print(
        f"midpoint in the band from {JUDGED_FROM_MS} ms on: {known}/{phases} phases (step instant known), ",
        end="",
    )
    print(f"{unknown}/{phases} (known within +-5 ms)")
    print(
        f"one linear programme over {JUDGED_FROM_MS} ms of replies:",
        f"median {1e3 * np.median(lp_s):.2f} ms (2 per joint per cycle)",
    )


if __name__ == "__main__":
    main()
