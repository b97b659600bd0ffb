"""Quintic moves: coefficients through (p, v, a) at both ends, their evaluation, and the approach from
rest at the current position to a trajectory's first sample. Pure."""

from __future__ import annotations

from typing import Any

import numpy as np

from ndoarm.control.model import Vec3
from ndoarm.trajectory.sources import Sampled, TrajectoryError


def quintic(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, T: float) -> tuple[float, ...]:
    """Coefficients c0..c5 of the quintic through (p, v, a) at 0 and T."""
    T2, T3, T4, T5 = T * T, T**3, T**4, T**5
    c0, c1, c2 = p0, v0, a0 / 2.0
    h = p1 - (c0 + c1 * T + c2 * T2)
    dv = v1 - (c1 + 2 * c2 * T)
    da = a1 - 2 * c2
    c3 = (10 * h - 4 * dv * T + 0.5 * da * T2) / T3
    c4 = (-15 * h + 7 * dv * T - da * T2) / T4
    c5 = (6 * h - 3 * dv * T + 0.5 * da * T2) / T5
    return (c0, c1, c2, c3, c4, c5)


def eval_quintic(c: tuple[float, ...], t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c0, c1, c2, c3, c4, c5 = c
    q = c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5))))
    qd = c1 + t * (2 * c2 + t * (3 * c3 + t * (4 * c4 + t * 5 * c5)))
    qdd = 2 * c2 + t * (6 * c3 + t * (12 * c4 + t * 20 * c5))
    return q, qd, qdd


def stop_quintic(p: float, v: float, a: float, T: float) -> tuple[float, ...]:
    """From (p, v, a) to rest over T, ending where a constant deceleration would have stopped."""
    return quintic(p, v, a, p + 0.5 * v * T, 0.0, 0.0, T)


def _sample(coeffs: list[tuple[float, ...]], ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One quintic per joint, sampled at ts: (q, qd, qdd), each of shape (len(ts), 3)."""
    parts = [eval_quintic(c, ts) for c in coeffs]
    return tuple(np.stack([p[d] for p in parts], axis=1) for d in range(3))  # type: ignore[return-value]


LEAD_IN_SHARE = 0.9  # of approach_margin: the furthest before a moving first sample its lead-in starts
# (CHOSEN)
LEAD_IN_ACCEL = 1.0  # rad/s^2: the lead-in's peak acceleration where the margin allows (CHOSEN: as gentle
# as the paper trajectory's own reversals; the contact detector's residual at a reversal grows with it)
MAX_LEAD_IN_S = 3.0  # the lead-in's longest duration (CHOSEN)


def _rest_to_rest(q_start: Vec3, q_end: list[float], P: float, safety: Any, min_time: float):
    """The shortest quintic from rest to rest (in 0.1 s steps from ``min_time``) within approach_speed
    and the acceleration limits: monotone on every joint, so it never leaves the box of its ends."""
    dist = max(abs(q_end[j] - q_start[j]) for j in range(3))
    T = max(min_time, 1.875 * dist / safety.approach_speed)
    for _ in range(400):
        n = round(T / P)
        ts = np.arange(n) * P
        q, qd, qdd = _sample([quintic(q_start[j], 0.0, 0.0, q_end[j], 0.0, 0.0, n * P) for j in range(3)], ts)
        if all(
            np.abs(qd[:, j]).max() <= safety.approach_speed
            and np.abs(qdd[:, j]).max() <= safety.acceleration_limit[j]
            for j in range(3)
        ):
            break
        T += 0.1
    return q, qd, qdd


def with_approach(tr: Sampled, q_start: Vec3, safety: Any, min_time: float = 0.5) -> tuple[Sampled, int]:
    """Prepend the approach from rest at q_start to the trajectory's first (q, qd, qdd): a quintic from
    rest to rest (the shortest, in 0.1 s steps from ``min_time``, within ``approach_speed`` and the
    acceleration limits: monotone, no swing) and, when the first sample is moving, a lead-in: from rest
    a short distance before it (at most LEAD_IN_SHARE of ``approach_margin``) up to its velocity and
    acceleration, a smoothstep in velocity. (One quintic from rest straight to a moving sample swings,
    the further the longer it is.) The whole approach stays within the box of start and target plus
    ``approach_margin`` on every joint, and within the acceleration limits; otherwise TrajectoryError in
    the file's terms. Returns (plan, approach samples)."""
    P = tr.period
    first = tr.at(0)
    m = safety.approach_margin
    v0, a0 = list(first.qd), list(first.qdd)
    moving = any(abs(v0[j]) > 1e-12 or abs(a0[j]) > 1e-12 for j in range(3))
    if moving:
        vmax = max(abs(x) for x in v0)
        # a smoothstep in velocity to vmax over tau peaks at 1.5 vmax / tau and covers vmax tau / 2
        tau = (
            1.0
            if vmax == 0.0
            else min(MAX_LEAD_IN_S, 1.5 * vmax / LEAD_IN_ACCEL, LEAD_IN_SHARE * 2.0 * m / vmax)
        )
        nl = max(10, round(tau / P))
        tau = nl * P
        q_lead = [first.q[j] - v0[j] * tau / 2.0 + a0[j] * tau * tau / 12.0 for j in range(3)]
    else:
        nl, tau, q_lead = 0, 0.0, list(first.q)
    q, qd, qdd = _rest_to_rest(q_start, q_lead, P, safety, min_time)
    if nl:
        ts = np.arange(nl) * P
        lq, lqd, lqdd = _sample(
            [quintic(q_lead[j], 0.0, 0.0, first.q[j], v0[j], a0[j], tau) for j in range(3)], ts
        )
        q, qd, qdd = np.concatenate([q, lq]), np.concatenate([qd, lqd]), np.concatenate([qdd, lqdd])
    box = [(min(q_start[j], first.q[j]) - m, max(q_start[j], first.q[j]) + m) for j in range(3)]
    for j in range(3):
        lo, hi = box[j]
        worst = float(q[:, j].max() if q[:, j].max() - hi >= lo - q[:, j].min() else q[:, j].min())
        acc = float(np.abs(qdd[:, j]).max())
        why = ""
        if not lo - 1e-12 <= worst <= hi + 1e-12:
            why = (
                f"the approach would take joint {j + 1} to {worst:.3f} rad, outside [{lo:.3f}, {hi:.3f}]"
                f" (start and target +- approach_margin {m:g} rad)"
            )
        elif acc > safety.acceleration_limit[j]:
            why = (
                f"reaching it needs {acc:.3g} rad/s^2 on joint {j + 1} within approach_margin {m:g} rad"
                f" (acceleration limit {safety.acceleration_limit[j]:g})"
            )
        if why:
            v = [round(float(x), 3) for x in v0]
            a = [round(float(x), 3) for x in a0]
            raise TrajectoryError(
                f"{tr.name} starts with qd = {v} rad/s, qdd = {a} rad/s^2 at its first row (t = 0 s in the"
                f" file): {why}. Start it at rest (qd = qdd = 0 at its first row), or slower",
                t=0.0,
            )
    n = q.shape[0]
    plan = Sampled(
        tr.name,
        P,
        np.concatenate([q, tr.q]),
        np.concatenate([qd, tr.qd]),
        np.concatenate([qdd, tr.qdd]),
    )
    return plan, n


def at_rest(tr: Sampled, tol: float = 1e-9) -> bool:
    return bool(np.all(np.abs(tr.qd[-1]) <= tol) and np.all(np.abs(tr.qdd[-1]) <= tol))


def with_stop(tr: Sampled, safety: Any, min_time: float | None = None) -> tuple[Sampled, float]:
    """Append a quintic from the last (q, qd, qdd) to rest where a constant deceleration would have
    stopped (q + qd T / 2), so that no trajectory ends moving. Its duration is the shortest (in 0.1 s
    steps from ``stop_time_s``) within the velocity and acceleration limits. Returns (trajectory, its
    length in seconds; 0 when the trajectory already ends at rest)."""
    if at_rest(tr):
        return tr, 0.0
    P = tr.period
    q0, v0, a0 = tr.q[-1], tr.qd[-1], tr.qdd[-1]
    T = safety.stop_time_s if min_time is None else min_time
    for _ in range(600):
        n = max(1, round(T / P))
        ts = np.arange(1, n + 1) * P
        q, qd, qdd = _sample([stop_quintic(q0[j], v0[j], a0[j], n * P) for j in range(3)], ts)
        if all(
            np.abs(qdd[:, j]).max() <= safety.acceleration_limit[j]
            and np.abs(qd[:, j]).max() <= safety.velocity_limit[j]
            for j in range(3)
        ):
            break
        T += 0.1
    qd[-1] = 0.0  # exactly at rest (the quintic's end, up to rounding)
    qdd[-1] = 0.0
    out = Sampled(
        tr.name, P, np.concatenate([tr.q, q]), np.concatenate([tr.qd, qd]), np.concatenate([tr.qdd, qdd])
    )
    return out, n * P
