"""What the discrete controller does with a one-sample-old, quantized reply before the law sees it
(docs/controller.md 8g-8i), pure functions on 3-tuples:

- the velocity kept inside the quantization cell the reply allows (8h),
- the velocity prior corrected by the position the reply allows (8l),
- the one-step prediction of the reply to the command instant (8g),
- the friction feed-forward from the reference velocity (8i).
"""

from __future__ import annotations

import math

from ndoarm.control.model import Terms, Vec3


def in_cell(prior: Vec3, reply: Vec3, half: Vec3) -> Vec3:
    """eq. 8h: the model's prior for this reply, clamped into [reply - half, reply + half] per joint: the
    set of true values the reply's encoding maps to the value received."""
    return (
        min(max(prior[0], reply[0] - half[0]), reply[0] + half[0]),
        min(max(prior[1], reply[1] - half[1]), reply[1] + half[1]),
        min(max(prior[2], reply[2] - half[2]), reply[2] + half[2]),
    )


def innovate(prior_qd: Vec3, prior_q: Vec3, q: Vec3, k: float) -> Vec3:
    """eq. 8l: the velocity prior moved by k (position_gain / T) times the position estimate's departure
    from its own prior: q is the prior clamped into the reply's position cell (8h), so the two differ
    only where the prior's position left the cell, and the velocity that carried it there was off."""
    return (
        prior_qd[0] + k * (q[0] - prior_q[0]),
        prior_qd[1] + k * (q[1] - prior_q[1]),
        prior_qd[2] + k * (q[2] - prior_q[2]),
    )


def in_cells(
    q: Vec3, qd: Vec3, prior_q: Vec3 | None, prior_qd: Vec3, qcell: Vec3 | None, cell: Vec3 | None, k: float
) -> tuple[Vec3, Vec3]:
    """The reply (q, qd) as the estimate takes it: the position prior kept in the reply's position cell
    (8h), the velocity prior corrected by that position (8l, k = position_gain / T; 0: off) and kept in
    the velocity cell (8h). A cell that is None leaves that part of the reply as received.

    :func:`in_cell` and :func:`innovate` written out on locals (the controller's every step): the
    clamps are ``min(max(p, lo), hi)`` exactly, NaN and signed zeros included (max keeps its first
    argument unless the second is greater, min unless the second is smaller); tests/test_feedback.py
    checks it against the two functions."""
    if qcell is not None and prior_q is not None:
        r0, r1, r2 = q
        p0, p1, p2 = prior_q
        h0, h1, h2 = qcell
        lo, hi = r0 - h0, r0 + h0
        x0 = lo if lo > p0 else p0
        x0 = hi if hi < x0 else x0
        lo, hi = r1 - h1, r1 + h1
        x1 = lo if lo > p1 else p1
        x1 = hi if hi < x1 else x1
        lo, hi = r2 - h2, r2 + h2
        x2 = lo if lo > p2 else p2
        x2 = hi if hi < x2 else x2
        if k:  # eq. 8l
            prior_qd = (
                prior_qd[0] + k * (x0 - p0),
                prior_qd[1] + k * (x1 - p1),
                prior_qd[2] + k * (x2 - p2),
            )
        q = (x0, x1, x2)
    if cell is not None:
        r0, r1, r2 = qd
        p0, p1, p2 = prior_qd
        h0, h1, h2 = cell
        lo, hi = r0 - h0, r0 + h0
        x0 = lo if lo > p0 else p0
        x0 = hi if hi < x0 else x0
        lo, hi = r1 - h1, r1 + h1
        x1 = lo if lo > p1 else p1
        x1 = hi if hi < x1 else x1
        lo, hi = r2 - h2, r2 + h2
        x2 = lo if lo > p2 else p2
        x2 = hi if hi < x2 else x2
        qd = (x0, x1, x2)
    return q, qd


def predict(t: Terms, cqd: Vec3, q: Vec3, qd: Vec3, u: Vec3, dhat: Vec3, dt: float) -> tuple[Vec3, Vec3]:
    """eq. 8g: (q, qd) one period ahead under the torque u that acts over it, on the nominal model with
    the estimated disturbance: qdd = M0^-1 (u + D_hat - C0 qd - G0), q+ = q + T qd + T^2/2 qdd,
    qd+ = qd + T qdd. (model.py's ``solve_mass`` written out: this runs once or twice a step.)"""
    m11, m22, m23, m33, _, _, _, g2, g3 = t
    f1 = u[1] + dhat[1] - cqd[1] - g2
    f2 = u[2] + dhat[2] - cqd[2] - g3
    det = m22 * m33 - m23 * m23
    a0 = (u[0] + dhat[0] - cqd[0]) / m11
    a1 = (m33 * f1 - m23 * f2) / det
    a2 = (m22 * f2 - m23 * f1) / det
    h = 0.5 * dt * dt
    q0, q1, q2 = q
    v0, v1, v2 = qd
    return (
        (q0 + dt * v0 + h * a0, q1 + dt * v1 + h * a1, q2 + dt * v2 + h * a2),
        (v0 + dt * a0, v1 + dt * a1, v2 + dt * a2),
    )


def predict_pair(
    t: Terms, cqd: Vec3, q: Vec3, qd: Vec3, u: Vec3, dhat: Vec3, dp: Vec3, dt: float
) -> tuple[Vec3, Vec3, Vec3, Vec3]:
    """:func:`predict` under D_hat = dhat and under dp, in one pass (the controller's every step when
    the prior takes a filtered D_hat, 5.5): the same expressions as two calls, bit for bit
    (tests/test_feedback.py), sharing M0's inverse and the terms that do not depend on D_hat."""
    m11, m22, m23, m33, _, _, _, g2, g3 = t
    u0, u1, u2 = u
    c0, c1, c2 = cqd
    det = m22 * m33 - m23 * m23
    h = 0.5 * dt * dt
    q0, q1, q2 = q
    v0, v1, v2 = qd
    f1 = u1 + dhat[1] - c1 - g2
    f2 = u2 + dhat[2] - c2 - g3
    a0 = (u0 + dhat[0] - c0) / m11
    a1 = (m33 * f1 - m23 * f2) / det
    a2 = (m22 * f2 - m23 * f1) / det
    f1 = u1 + dp[1] - c1 - g2
    f2 = u2 + dp[2] - c2 - g3
    b0 = (u0 + dp[0] - c0) / m11
    b1 = (m33 * f1 - m23 * f2) / det
    b2 = (m22 * f2 - m23 * f1) / det
    return (
        (q0 + dt * v0 + h * a0, q1 + dt * v1 + h * a1, q2 + dt * v2 + h * a2),
        (v0 + dt * a0, v1 + dt * a1, v2 + dt * a2),
        (q0 + dt * v0 + h * b0, q1 + dt * v1 + h * b1, q2 + dt * v2 + h * b2),
        (v0 + dt * b0, v1 + dt * b1, v2 + dt * b2),
    )


def friction_model(coulomb: Vec3, viscous: Vec3, band: float, v: Vec3) -> Vec3:
    """eq. 8i: F_hat(v) = F_c tanh(v / band) + F_v v, the identified joint friction at velocity v."""
    return (
        coulomb[0] * math.tanh(v[0] / band) + viscous[0] * v[0],
        coulomb[1] * math.tanh(v[1] / band) + viscous[1] * v[1],
        coulomb[2] * math.tanh(v[2] / band) + viscous[2] * v[2],
    )
