"""Quintic moves: coefficients through (p, v, a) at both ends, their evaluation, and the approach from
rest at the current position to a trajectory's first sample. Pure."""

from __future__ import annotations

from typing import Any

import numpy as np

from ndoarm.control.model import Vec3
from ndoarm.trajectory.sources import Sampled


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


def with_approach(tr: Sampled, q_start: Vec3, safety: Any, min_time: float = 0.5) -> tuple[Sampled, int]:
    """Prepend a quintic move from rest at q_start to the trajectory's first (q, qd, qdd). Its duration
    is the shortest (in 0.1 s steps from ``min_time``) whose peak speed stays within ``approach_speed``
    and whose acceleration stays within the acceleration limits. Returns (plan, approach samples)."""
    P = tr.period
    first = tr.at(0)
    dist = max(abs(first.q[j] - q_start[j]) for j in range(3))
    T = max(min_time, 1.875 * dist / safety.approach_speed)
    for _ in range(200):
        n = round(T / P)
        ts = np.arange(n) * P
        q, qd, qdd = _sample(
            [quintic(q_start[j], 0.0, 0.0, first.q[j], first.qd[j], first.qdd[j], n * P) for j in range(3)],
            ts,
        )
        speed_ok = all(
            np.abs(qd[:, j]).max() <= max(safety.approach_speed, abs(first.qd[j])) for j in range(3)
        )
        acc_ok = all(np.abs(qdd[:, j]).max() <= safety.acceleration_limit[j] for j in range(3))
        if speed_ok and acc_ok:
            break
        T += 0.1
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
