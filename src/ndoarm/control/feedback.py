"""What the discrete controller does with a one-sample-old, quantized reply before the law sees it
(docs/controller.md 8g-8i), pure functions on 3-tuples:

- the velocity kept inside the quantization cell the reply allows (8h),
- the velocity prior corrected by the position the reply allows (8l),
- the one-step prediction of the reply to the command instant (8g),
- the friction feed-forward from the reference velocity (8i).
"""

from __future__ import annotations

import math

from ndoarm.control.model import Terms, Vec3, solve_mass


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
    the velocity cell (8h). A cell that is None leaves that part of the reply as received."""
    if qcell is not None and prior_q is not None:
        qc = in_cell(prior_q, q, qcell)
        if k:
            prior_qd = innovate(prior_qd, prior_q, qc, k)
        q = qc
    if cell is not None:
        qd = in_cell(prior_qd, qd, cell)
    return q, qd


def predict(t: Terms, cqd: Vec3, q: Vec3, qd: Vec3, u: Vec3, dhat: Vec3, dt: float) -> tuple[Vec3, Vec3]:
    """eq. 8g: (q, qd) one period ahead under the torque u that acts over it, on the nominal model with
    the estimated disturbance: qdd = M0^-1 (u + D_hat - C0 qd - G0), q+ = q + T qd + T^2/2 qdd,
    qd+ = qd + T qdd."""
    a = solve_mass(
        t,
        (u[0] + dhat[0] - cqd[0], u[1] + dhat[1] - cqd[1] - t.G2, u[2] + dhat[2] - cqd[2] - t.G3),
    )
    h = 0.5 * dt * dt
    return (
        (q[0] + dt * qd[0] + h * a[0], q[1] + dt * qd[1] + h * a[1], q[2] + dt * qd[2] + h * a[2]),
        (qd[0] + dt * a[0], qd[1] + dt * a[1], qd[2] + dt * a[2]),
    )


def friction_model(coulomb: Vec3, viscous: Vec3, band: float, v: Vec3) -> Vec3:
    """eq. 8i: F_hat(v) = F_c tanh(v / band) + F_v v, the identified joint friction at velocity v."""
    return (
        coulomb[0] * math.tanh(v[0] / band) + viscous[0] * v[0],
        coulomb[1] * math.tanh(v[1] / band) + viscous[1] * v[1],
        coulomb[2] * math.tanh(v[2] / band) + viscous[2] * v[2],
    )
