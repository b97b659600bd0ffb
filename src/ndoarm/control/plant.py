"""The true plant: rigid-body dynamics (model.py, true parameters), viscous + Coulomb friction, and an
external torque disturbance, integrated with fixed-step RK4 with the input torque held over the step.
Pure (no clock, no IO): the offline simulator and ndo-simarm both drive it."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ndoarm.control.model import ArmParams, Vec3, consts, forward_dynamics

State6 = tuple[float, float, float, float, float, float]


def rk4_hold(
    p: ArmParams,
    x: State6,
    tau: Vec3,
    dt: float,
    n: int,
    extra: Callable[[Vec3, Vec3], Vec3] | None = None,
    a0: Vec3 | None = None,
) -> State6:
    """Advance (q, qd) by n RK4 steps of dt with tau held constant (plus ``extra(q, qd)``, a state-dependent
    joint torque evaluated at every stage: the simulated arm's mechanical stops). ``a0``: the acceleration
    at x under tau, when the caller has it already (the first stage of the first step)."""
    k = consts(p)
    q1, q2, q3, v1, v2, v3 = x
    h = 0.5 * dt
    s = dt / 6.0
    fd = forward_dynamics
    if extra is not None:
        extra_f = extra

        def fd(p: ArmParams, k: Any, q: Vec3, v: Vec3, tau: Vec3) -> Vec3:
            e = extra_f(q, v)
            return forward_dynamics(p, k, q, v, (tau[0] + e[0], tau[1] + e[1], tau[2] + e[2]))

    for step in range(n):
        if step == 0 and a0 is not None and extra is None:
            a1, a2, a3 = a0
        else:
            a1, a2, a3 = fd(p, k, (q1, q2, q3), (v1, v2, v3), tau)
        w1, w2, w3 = v1 + h * a1, v2 + h * a2, v3 + h * a3
        b1, b2, b3 = fd(p, k, (q1 + h * v1, q2 + h * v2, q3 + h * v3), (w1, w2, w3), tau)
        u1, u2, u3 = v1 + h * b1, v2 + h * b2, v3 + h * b3
        c1, c2, c3 = fd(p, k, (q1 + h * w1, q2 + h * w2, q3 + h * w3), (u1, u2, u3), tau)
        y1, y2, y3 = v1 + dt * c1, v2 + dt * c2, v3 + dt * c3
        e1, e2, e3 = fd(p, k, (q1 + dt * u1, q2 + dt * u2, q3 + dt * u3), (y1, y2, y3), tau)
        q1 += s * (v1 + 2.0 * (w1 + u1) + y1)
        q2 += s * (v2 + 2.0 * (w2 + u2) + y2)
        q3 += s * (v3 + 2.0 * (w3 + u3) + y3)
        v1 += s * (a1 + 2.0 * (b1 + c1) + e1)
        v2 += s * (a2 + 2.0 * (b2 + c2) + e2)
        v3 += s * (a3 + 2.0 * (b3 + c3) + e3)
    return (q1, q2, q3, v1, v2, v3)
