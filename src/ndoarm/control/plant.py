"""The true plant: rigid-body dynamics (model.py, true parameters), stick-slip joint friction (eq. 2.3a of
docs/controller.md: Coulomb + viscous while a joint slips, static friction holding it while it sticks)
and an external torque disturbance, integrated with fixed-step RK4 with the input torque held over the
step. Pure (no clock, no IO): the offline simulator's sampled mode and ndo-simarm both drive it.

The friction is discontinuous where a joint's velocity reaches zero. RK4 is not stepped across that:
over a step each joint keeps a *mode* (slipping forwards, backwards, or stuck), which makes the right-hand
side smooth, and a step in which a slipping joint's velocity would change sign is cut at the crossing
(located from the step's own velocities), the joint set to rest there, its mode decided again (eq. 2.3a:
it sticks while the torque that holds it is within the static level) and the rest of the step taken
(docs/controller.md 3.1). So the model does not depend on the step, and the step can be chosen for the
smooth dynamics alone."""

from __future__ import annotations

import math
from collections.abc import Callable

from ndoarm.control.model import ArmParams, Consts, Vec3, _cos, _sin, consts

State6 = tuple[float, float, float, float, float, float]
Mode = tuple[int, int, int]  # per joint: +1 / -1 slipping that way, 0 stuck (its velocity exactly 0)
Extra = Callable[[Vec3, Vec3], Vec3]

_exp = math.exp
MAX_EVENTS = 8  # CHOSEN: velocity zero crossings located in one step (3 joints; each one again is rare)


def slip_friction(eta: float, fc: float, fs: float, v: float, s: int, vs: float = 1.0) -> float:
    """Eqs. 2.3a-b, slipping: the friction torque of a joint slipping in direction s (+1 / -1) at
    velocity v, eta v + (F_c + (F_s - F_c) exp(-(v / v_s)^2)) s: Coulomb and viscous, plus the Stribeck
    term where the static level F_s is above F_c (it is smooth in v, so the mode-wise stepping holds)."""
    if fs > fc:
        x = v / vs
        return eta * v + (fc + (fs - fc) * _exp(-x * x)) * s
    return eta * v + fc * s


def ripple_torque(p: ArmParams, q: Vec3) -> Vec3:
    """Eq. 2.3c: the position-dependent torque ripple (cogging and the motor's torque ripple) the
    motors add to their command, A_j sin(n_j q_j), n_j periods per joint revolution."""
    a, n = p.ripple, p.ripple_cycles
    return (a[0] * _sin(n[0] * q[0]), a[1] * _sin(n[1] * q[1]), a[2] * _sin(n[2] * q[2]))


def stuck(r: float, fs: float) -> bool:
    """Eq. 2.3a, sticking: a joint at rest stays at rest while the torque r that holds it there (the
    friction torque that keeps its acceleration zero) is within the static level: |r| <= F_s."""
    return -fs <= r <= fs


def _static(p: ArmParams) -> Vec3:
    """F_s per joint (eqs. 2.3a-b): F_c where the arm has no static level above it."""
    r = p.static_ratio
    return p.coulomb if r[0] == 1.0 and r[1] == 1.0 and r[2] == 1.0 else p.static


def accel_mode(p: ArmParams, k: Consts, q: Vec3, v: Vec3, tau: Vec3, mode: Mode) -> tuple[Vec3, Vec3]:
    """(qdd, r) of M qdd + C qd + G + F = tau (eqs. 1-2, section 2.1) with F per eq. 2.3a in the given
    mode: a slipping joint's F from :func:`slip_friction`; a stuck joint has qdd_j = 0 and r_j is the
    friction torque that takes (r_j = 0 for a slipping joint). M is block diagonal (joint 1 alone, 2 and
    3 coupled), so a stuck joint of the 2x2 block changes its partner's acceleration."""
    q2 = q[1]
    q23 = q2 + q[2]
    c2 = _cos(q2)
    s2 = _sin(q2)
    c23 = _cos(q23)
    s23 = _sin(q23)
    c3 = _cos(q[2])
    a, b, c = k.a, k.b, k.c
    cs23 = c * c23 * s23
    m11 = k.I1 + a * c2 * c2 + b * c2 * c23 + c * c23 * c23
    m22 = a + c + b * c3 + k.r2
    m23 = c + 0.5 * b * c3
    m33 = c + k.r3
    d2 = -2.0 * a * c2 * s2 - b * (s2 * c23 + c2 * s23) - 2.0 * cs23
    d3 = -b * c2 * s23 - 2.0 * cs23
    hb = 0.5 * b * _sin(q[2])
    v1, v2, v3 = v
    g3 = k.g3 * c23
    # f = tau - C qd - G (the friction apart)
    f1 = tau[0] - v1 * (d2 * v2 + d3 * v3)
    f2 = tau[1] + 0.5 * d2 * v1 * v1 + hb * (2.0 * v2 + v3) * v3 - k.g2 * c2 - g3
    f3 = tau[2] + 0.5 * d3 * v1 * v1 - hb * v2 * v2 - g3
    rp = p.ripple
    if rp[0] or rp[1] or rp[2]:  # eq. 2.3c
        e = ripple_torque(p, q)
        f1, f2, f3 = f1 + e[0], f2 + e[1], f3 + e[2]
    eta = p.viscous
    fc = p.coulomb
    fs = _static(p)
    vs = p.stribeck_velocity
    s1, s2_, s3 = mode
    if s1:
        a1, r1 = (f1 - slip_friction(eta[0], fc[0], fs[0], v1, s1, vs[0])) / m11, 0.0
    else:
        a1, r1 = 0.0, f1
    r2 = r3 = 0.0
    if s2_ and s3:
        g2_ = f2 - slip_friction(eta[1], fc[1], fs[1], v2, s2_, vs[1])
        g3_ = f3 - slip_friction(eta[2], fc[2], fs[2], v3, s3, vs[2])
        det = m22 * m33 - m23 * m23
        a2, a3 = (m33 * g2_ - m23 * g3_) / det, (m22 * g3_ - m23 * g2_) / det
    elif s3:  # joint 2 stuck: a2 = 0, so m33 a3 = f3 - F3 and r2 = f2 - m23 a3
        a2, a3 = 0.0, (f3 - slip_friction(eta[2], fc[2], fs[2], v3, s3, vs[2])) / m33
        r2 = f2 - m23 * a3
    elif s2_:  # joint 3 stuck
        a2, a3 = (f2 - slip_friction(eta[1], fc[1], fs[1], v2, s2_, vs[1])) / m22, 0.0
        r3 = f3 - m23 * a2
    else:
        a2 = a3 = 0.0
        r2, r3 = f2, f3
    return (a1, a2, a3), (r1, r2, r3)


def _sgn(x: float) -> int:
    return 1 if x > 0.0 else (-1 if x < 0.0 else 0)


def _tau_at(tau: Vec3, extra: Extra | None, q: Vec3, v: Vec3) -> Vec3:
    if extra is None:
        return tau
    e = extra(q, v)
    return (tau[0] + e[0], tau[1] + e[1], tau[2] + e[2])


def decide(p: ArmParams, k: Consts, x: State6, tau: Vec3, extra: Extra | None = None) -> tuple[Mode, Vec3]:
    """The mode at x and the acceleration in it (eq. 2.3a). A moving joint slips its own way (a joint
    without friction always slips: nothing to stick on); a joint at rest sticks unless the torque that
    would hold it exceeds F_s, and then it breaks away in the direction of that torque. Where several
    would break away, the one furthest beyond its F_s goes first and the others are judged again.

    The mode found must be consistent for every joint at rest: a stuck one held within F_s, and one that
    slips from rest accelerating the way it slips (else its friction would push it). Through the 2-3
    coupling a joint's break-away can turn its partner's acceleration around; then every mode of the
    joints at rest is tried (at most 27) and the first consistent one, in a fixed order, is taken."""
    q = (x[0], x[1], x[2])
    v = (x[3], x[4], x[5])
    fc = p.coulomb
    fs = _static(p)
    m = [_sgn(v[j]) if fc[j] > 0.0 or fs[j] > 0.0 else 1 for j in (0, 1, 2)]
    rest = [j for j in (0, 1, 2) if m[j] == 0]
    t = _tau_at(tau, extra, q, v)
    while True:
        mode = (m[0], m[1], m[2])
        acc, r = accel_mode(p, k, q, v, t, mode)
        worst, over = -1, 1.0
        for j in (0, 1, 2):
            if m[j] == 0 and not stuck(r[j], fs[j]):
                ratio = abs(r[j]) / fs[j] if fs[j] > 0.0 else float("inf")
                if worst < 0 or ratio > over:
                    worst, over = j, ratio
        if worst < 0:
            break
        m[worst] = 1 if r[worst] > 0.0 else -1
    if _consistent(rest, mode, acc, r, fs):
        return mode, acc
    for trial in _modes(m, rest):
        a2, r2 = accel_mode(p, k, q, v, t, trial)
        if _consistent(rest, trial, a2, r2, fs):
            return trial, a2
    return mode, acc  # none consistent (not met with a positive definite M): the greedy mode


def _consistent(rest: list[int], mode: Mode, acc: Vec3, r: Vec3, fs: Vec3) -> bool:
    """Eq. 2.3a at the joints at rest: stuck within F_s, or slipping the way they accelerate."""
    for j in rest:
        if mode[j] == 0:
            if not stuck(r[j], fs[j]):
                return False
        elif acc[j] * mode[j] < 0.0:
            return False
    return True


def _modes(m: list[int], rest: list[int]) -> list[Mode]:
    """Every mode with the moving joints as in m and each joint at rest stuck, forwards or backwards."""
    out: list[Mode] = []
    for code in range(3 ** len(rest)):
        trial = list(m)
        for j in rest:
            trial[j] = (0, 1, -1)[code % 3]
            code //= 3
        out.append((trial[0], trial[1], trial[2]))
    return out


def plant_accel(p: ArmParams, x: State6, tau: Vec3, k: Consts | None = None) -> tuple[Mode, Vec3]:
    """The true plant's mode and acceleration at x under tau (the first stage of the next step)."""
    return decide(p, consts(p) if k is None else k, x, tau)


def _rk4(
    p: ArmParams,
    k: Consts,
    x: State6,
    tau: Vec3,
    dt: float,
    mode: Mode,
    acc: Vec3,
    extra: Extra | None,
) -> State6:
    """One RK4 step of dt in a fixed mode (a smooth right-hand side); ``acc``: the first stage."""
    q1, q2, q3, v1, v2, v3 = x
    h = 0.5 * dt
    a1, a2, a3 = acc
    w1, w2, w3 = v1 + h * a1, v2 + h * a2, v3 + h * a3
    qb = (q1 + h * v1, q2 + h * v2, q3 + h * v3)
    (b1, b2, b3), _ = accel_mode(p, k, qb, (w1, w2, w3), _tau_at(tau, extra, qb, (w1, w2, w3)), mode)
    u1, u2, u3 = v1 + h * b1, v2 + h * b2, v3 + h * b3
    qc = (q1 + h * w1, q2 + h * w2, q3 + h * w3)
    (c1, c2, c3), _ = accel_mode(p, k, qc, (u1, u2, u3), _tau_at(tau, extra, qc, (u1, u2, u3)), mode)
    y1, y2, y3 = v1 + dt * c1, v2 + dt * c2, v3 + dt * c3
    qe = (q1 + dt * u1, q2 + dt * u2, q3 + dt * u3)
    (e1, e2, e3), _ = accel_mode(p, k, qe, (y1, y2, y3), _tau_at(tau, extra, qe, (y1, y2, y3)), mode)
    s = dt / 6.0
    return (
        q1 + s * (v1 + 2.0 * (w1 + u1) + y1),
        q2 + s * (v2 + 2.0 * (w2 + u2) + y2),
        q3 + s * (v3 + 2.0 * (w3 + u3) + y3),
        v1 + s * (a1 + 2.0 * (b1 + c1) + e1),
        v2 + s * (a2 + 2.0 * (b2 + c2) + e2),
        v3 + s * (a3 + 2.0 * (b3 + c3) + e3),
    )


def _crossing(v0: float, a0: float, v1: float, dt: float) -> float:
    """When (in (0, dt]) the velocity, v0 at the start with slope a0 and v1 at the end, reaches zero:
    the root of the quadratic through them (one Newton step from the chord's root). From rest (v0 = 0)
    the root other than 0: -a0 / c (0 when a0 = 0: the caller then does not cut)."""
    c = (v1 - v0 - a0 * dt) / (dt * dt)
    if v0 == 0.0:
        return min(max(-a0 / c, 0.0), dt) if c != 0.0 else 0.0
    t = dt * v0 / (v0 - v1)
    g = a0 + 2.0 * c * t
    if g != 0.0:
        t2 = t - (v0 + a0 * t + c * t * t) / g
        if 0.0 < t2 <= dt:
            t = t2
    return min(max(t, 0.0), dt)


def step(
    p: ArmParams,
    k: Consts,
    x: State6,
    tau: Vec3,
    dt: float,
    extra: Extra | None = None,
    first: tuple[Mode, Vec3] | None = None,
) -> State6:
    """One step of dt with tau held: RK4 in the mode at x, cut at each velocity zero crossing of a slipping
    joint with friction (the joint is put at rest there and every mode decided again)."""
    mode, acc = decide(p, k, x, tau, extra) if first is None else first
    fc = p.coulomb
    left = dt
    for _ in range(MAX_EVENTS):
        x1 = _rk4(p, k, x, tau, left, mode, acc, extra)
        when, j_at = left, -1
        for j in (0, 1, 2):
            s = mode[j]
            v0 = x[3 + j]
            if s and fc[j] > 0.0 and v0 * s >= 0.0 and x1[3 + j] * s < 0.0:
                # a joint that broke away from rest this step (v0 = 0) and turned back is cut too
                tj = _crossing(v0, acc[j], x1[3 + j], left)
                if tj > 0.0 and (tj < when or j_at < 0):
                    when, j_at = tj, j
        if j_at < 0:
            return x1
        xe = list(_rk4(p, k, x, tau, when, mode, acc, extra)) if when > 0.0 else list(x)
        xe[3 + j_at] = 0.0  # at rest at the crossing: eq. 2.3a decides what it does next
        x = (xe[0], xe[1], xe[2], xe[3], xe[4], xe[5])
        left -= when
        mode, acc = decide(p, k, x, tau, extra)
        if left <= 1e-12 * dt:
            return x
    return _rk4(p, k, x, tau, left, mode, acc, extra)  # out of events: the rest in the last mode


def rk4_hold(
    p: ArmParams,
    x: State6,
    tau: Vec3,
    dt: float,
    n: int,
    extra: Extra | None = None,
    first: tuple[Mode, Vec3] | None = None,
    k: Consts | None = None,
) -> State6:
    """Advance (q, qd) by n steps of dt (:func:`step`) with tau held constant (plus ``extra(q, qd)``, a
    state-dependent joint torque evaluated at every stage: the simulated arm's mechanical stops).
    ``first``: the mode and acceleration at x under tau (:func:`plant_accel`), when the caller has them
    already; ``k``: ``consts(p)``, when the caller keeps it."""
    kk = consts(p) if k is None else k
    for i in range(n):
        x = step(p, kk, x, tau, dt, extra, first if i == 0 and extra is None else None)
    return x
