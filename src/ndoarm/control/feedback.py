"""What the discrete controller does with a one-sample-old, quantized reply before the law sees it
(docs/controller.md 8g-8i), pure functions on 3-tuples:

- the velocity kept inside the quantization cell the reply allows (8h),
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
