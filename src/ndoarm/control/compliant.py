"""Eq. 2.3d of docs/controller.md: compliant joints, a two-mass model. A joint j with gear stiffness K_j > 0
has a rotor of its own (angle theta_j, the joint's reflected rotor_inertia J_j) coupled to its link by a
spring and a damper:

  J_j theta_dd_j = tau_j + ripple_j(theta_j) - F_j(theta_d_j) - tau_s_j          (the motor side)
  tau_s_j = K_j (theta_j - q_j) + B_j (theta_d_j - q_d_j)                        (the gear)
  M_l(q) q_dd + C(q, q_d) q_d + G(q) = tau_s on the compliant joints, tau - F on the rigid ones

M_l is M without the compliant joints' rotor inertia (it is on the motor side now); the friction F_j and
the ripple of a compliant joint act on its rotor, with the same stick-slip (eq. 2.3a) as a rigid joint's.
A rigid joint's rotor is its link (theta_j = q_j). The motor's encoder is on the rotor, so the replies
carry (theta, theta_d): :func:`measured`. The true link angle is q.

The state is 12 numbers: (q, q_d, theta, theta_d). Steps are RK4 in fixed friction modes, cut at each
velocity zero crossing of a side with friction (as control/plant.py does for the rigid arm), on substeps
short enough for the fastest mode at the step's pose (MODE_STEP; the mode of the configured frequency
is the one at q = 0: elsewhere the link's inertia, and so the mode, differs). External torques act on
the links (``extra``): a push on a link is beyond its gear.

Eq. 2.3e, backlash: a gear with play b_j (``backlash``, rad) transmits nothing while |theta_j - q_j| <=
b_j / 2; beyond it the spring and damper act on the excess, and the teeth can only push. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ndoarm.control.model import ArmParams, Consts, Vec3, _sin, consts, terms
from ndoarm.control.plant import Extra, Mode, _crossing, _sgn, accel_mode, decide, slip_friction

State12 = tuple[float, float, float, float, float, float, float, float, float, float, float, float]
MODE_STEP = 0.2  # CHOSEN: RK4 substeps with omega h <= 0.2 at the gear's fastest mode (phase error < 1e-4)
MAX_EVENTS = 12  # CHOSEN: velocity zero crossings located in one substep (6 sides; each again is rare)


def compliant(p: ArmParams) -> bool:
    k = p.stiffness
    return k[0] > 0.0 or k[1] > 0.0 or k[2] > 0.0


def from_mode(p: ArmParams, frequency_hz: Vec3, damping_ratio: Vec3) -> tuple[Vec3, Vec3]:
    """(K, B) per joint for a gear mode of the given frequency and damping ratio (0 Hz: rigid): the
    two-mass resonance omega^2 = K (1/J + 1/J_l), J the rotor's, J_l the link's own inertia M_l,jj at
    q = 0 (CHOSEN: the pose of the frequency's definition; M_l's diagonal, the 2-3 coupling left out),
    and B = 2 zeta omega J J_l / (J + J_l)."""
    jl = link_inertia(p)
    k, b = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    for j in (0, 1, 2):
        f, z, jm = frequency_hz[j], damping_ratio[j], p.rotor_inertia[j]
        if f > 0.0:
            if jm <= 0.0:
                raise ValueError(f"joint {j}: a compliant joint needs a rotor inertia > 0 (eq. 2.3d)")
            if j == 0 and p.yaw_inertia <= 0.0:
                raise ValueError("a compliant yaw needs its link's own inertia: yaw_inertia > 0 (eq. 2.3d)")
            w = 2.0 * math.pi * f
            je = jm * jl[j] / (jm + jl[j])
            k[j], b[j] = w * w * je, 2.0 * z * w * je
    return (k[0], k[1], k[2]), (b[0], b[1], b[2])


def link_inertia(p: ArmParams) -> Vec3:
    """M_l's diagonal at q = 0: each link's own inertia, no rotor (from_mode's definition)."""
    rigid = replace(p, rotor_inertia=(0.0, 0.0, 0.0), stiffness=(0.0, 0.0, 0.0), backlash=(0.0, 0.0, 0.0))
    t = terms(consts(rigid), 0.0, 0.0)
    return (t.m11, t.m22, t.m33)


@dataclass(frozen=True, slots=True)
class Gear:
    """The compliant arm's constants, made once: the link side's parameters (no friction, ripple or rotor
    at a compliant joint) and the motor sides'."""

    arm: ArmParams
    link: ArmParams
    k_link: Consts
    joints: tuple[int, ...]  # the compliant joints


def gear(p: ArmParams) -> Gear:
    c = tuple(j for j in (0, 1, 2) if p.stiffness[j] > 0.0)
    if 0 in c and p.yaw_inertia <= 0.0:
        raise ValueError("a compliant yaw needs its link's own inertia: yaw_inertia > 0 (eq. 2.3d)")

    def off(v: Vec3, x: float = 0.0) -> Vec3:
        return (x if 0 in c else v[0], x if 1 in c else v[1], x if 2 in c else v[2])

    link = replace(
        p,
        rotor_inertia=off(p.rotor_inertia),
        viscous=off(p.viscous),
        coulomb=off(p.coulomb),
        static_ratio=off(p.static_ratio, 1.0),
        ripple=off(p.ripple),
        stiffness=(0.0, 0.0, 0.0),
        gear_damping=(0.0, 0.0, 0.0),
        backlash=(0.0, 0.0, 0.0),
    )
    return Gear(p, link, consts(link), c)


def initial(q0: Vec3) -> State12:
    """At rest at q0, the springs relaxed (the gravity's deflection is taken up in the first steps)."""
    return (*q0, 0.0, 0.0, 0.0, *q0, 0.0, 0.0, 0.0)


def measured(x: State12) -> tuple[Vec3, Vec3]:
    """What the motors' encoders read: each rotor's angle and velocity (a rigid joint's is its link's)."""
    return (x[6], x[7], x[8]), (x[9], x[10], x[11])


def _gear_torque(g: Gear, x: State12) -> list[float]:
    """tau_s per joint (eq. 2.3d); with play (2.3e) the teeth touch beyond +-half of it and only push."""
    p = g.arm
    ts = [0.0, 0.0, 0.0]
    for j in g.joints:
        d, dv, h = x[6 + j] - x[j], x[9 + j] - x[3 + j], 0.5 * p.backlash[j]
        if h == 0.0:
            ts[j] = p.stiffness[j] * d + p.gear_damping[j] * dv
        elif d > h:
            ts[j] = max(0.0, p.stiffness[j] * (d - h) + p.gear_damping[j] * dv)
        elif d < -h:
            ts[j] = min(0.0, p.stiffness[j] * (d + h) + p.gear_damping[j] * dv)
    return ts


def _motor_force(g: Gear, x: State12, tau: Vec3, ts: list[float], j: int) -> float:
    """tau_j + ripple_j(theta_j) - tau_s_j: the motor side's force apart from its friction."""
    p = g.arm
    return tau[j] + p.ripple[j] * _sin(p.ripple_cycles[j] * x[6 + j]) - ts[j]


def _link_tau(g: Gear, tau: Vec3, ts: list[float]) -> Vec3:
    c = g.joints
    return (ts[0] if 0 in c else tau[0], ts[1] if 1 in c else tau[1], ts[2] if 2 in c else tau[2])


Modes = tuple[Mode, Mode]  # (the links', the rotors') per joint: +1 / -1 slipping, 0 stuck


def accel(g: Gear, x: State12, tau: Vec3, modes: Modes, extra: Extra | None = None) -> tuple[Vec3, Vec3]:
    """(q_dd, theta_dd) at x in the given modes (eq. 2.3d); a rigid joint's theta_dd is its q_dd.
    ``extra(q, q_d)``: a torque on the links (the simulated arm's mechanical stops)."""
    ts = _gear_torque(g, x)
    lt = _link_tau(g, tau, ts)
    q, v = (x[0], x[1], x[2]), (x[3], x[4], x[5])
    if extra is not None:
        e = extra(q, v)
        lt = (lt[0] + e[0], lt[1] + e[1], lt[2] + e[2])
    lm, mm = modes
    qdd, _ = accel_mode(g.link, g.k_link, q, v, lt, lm)
    p = g.arm
    th = [qdd[0], qdd[1], qdd[2]]
    for j in g.joints:
        if mm[j]:
            f = _motor_force(g, x, tau, ts, j)
            fr = slip_friction(
                p.viscous[j], p.coulomb[j], p.static[j], x[9 + j], mm[j], p.stribeck_velocity[j]
            )
            th[j] = (f - fr) / p.rotor_inertia[j]
        else:
            th[j] = 0.0
    return qdd, (th[0], th[1], th[2])


def decide_modes(g: Gear, x: State12, tau: Vec3, extra: Extra | None) -> tuple[Modes, Vec3, Vec3]:
    """The modes at x (eq. 2.3a on each side with friction) and the accelerations in them."""
    ts = _gear_torque(g, x)
    lt = _link_tau(g, tau, ts)
    if extra is not None:  # the stops act on the links
        e = extra((x[0], x[1], x[2]), (x[3], x[4], x[5]))
        lt = (lt[0] + e[0], lt[1] + e[1], lt[2] + e[2])
    lm, _ = decide(g.link, g.k_link, (x[0], x[1], x[2], x[3], x[4], x[5]), lt)
    p = g.arm
    mm = [0, 0, 0]
    for j in g.joints:
        w = x[9 + j]
        if w != 0.0 or (p.coulomb[j] <= 0.0 and p.static[j] <= 0.0):
            mm[j] = _sgn(w) or 1
        else:
            f = _motor_force(g, x, tau, ts, j)
            mm[j] = 0 if -p.static[j] <= f <= p.static[j] else _sgn(f)
    modes = (lm, (mm[0], mm[1], mm[2]))
    qdd, thdd = accel(g, x, tau, modes, extra)
    return modes, qdd, thdd


def _rk4(
    g: Gear, x: State12, tau: Vec3, dt: float, modes: Modes, first: tuple[Vec3, Vec3], extra: Extra | None
) -> State12:
    def f(y: State12, a: tuple[Vec3, Vec3] | None = None) -> list[float]:
        qdd, thdd = a if a is not None else accel(g, y, tau, modes, extra)
        return [y[3], y[4], y[5], *qdd, y[9], y[10], y[11], *thdd]

    k1 = f(x, first)
    y2 = tuple(a + 0.5 * dt * b for a, b in zip(x, k1, strict=True))
    k2 = f(y2)  # type: ignore[arg-type]
    y3 = tuple(a + 0.5 * dt * b for a, b in zip(x, k2, strict=True))
    k3 = f(y3)  # type: ignore[arg-type]
    y4 = tuple(a + dt * b for a, b in zip(x, k3, strict=True))
    k4 = f(y4)  # type: ignore[arg-type]
    s = dt / 6.0
    out = tuple(a + s * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4, strict=True))
    out = list(out)
    for j in (0, 1, 2):  # a rigid joint's rotor is its link, exactly
        if j not in g.joints:
            out[6 + j], out[9 + j] = out[j], out[3 + j]
    return tuple(out)  # type: ignore[return-value]


def _friction_sides(g: Gear) -> list[tuple[int, int]]:
    """(index of the velocity in the state, joint) of every side with friction: a rigid joint's link, a
    compliant joint's rotor."""
    p = g.arm
    out = []
    for j in (0, 1, 2):
        if p.coulomb[j] > 0.0:
            out.append((9 + j if j in g.joints else 3 + j, j))
    return out


def step(g: Gear, x: State12, tau: Vec3, dt: float, extra: Extra | None = None) -> State12:
    """One substep of dt with tau held, cut at the velocity zero crossings of the sides with friction."""
    modes, qdd, thdd = decide_modes(g, x, tau, extra)
    sides = _friction_sides(g)
    left = dt
    for _ in range(MAX_EVENTS):
        acc = (qdd, thdd)
        x1 = _rk4(g, x, tau, left, modes, acc, extra)
        when, at = left, -1
        for idx, j in sides:
            s = modes[1][j] if idx >= 9 else modes[0][j]
            v0 = x[idx]
            if s and v0 * s >= 0.0 and x1[idx] * s < 0.0:
                a0 = thdd[j] if idx >= 9 else qdd[j]
                tj = _crossing(v0, a0, x1[idx], left)
                if tj > 0.0 and (tj < when or at < 0):
                    when, at = tj, idx
        if at < 0:
            return x1
        xe = list(_rk4(g, x, tau, when, modes, acc, extra)) if when > 0.0 else list(x)
        xe[at] = 0.0
        if at < 6:  # a rigid joint: its rotor too
            xe[at + 6] = 0.0
        x = tuple(xe)  # type: ignore[assignment]
        left -= when
        modes, qdd, thdd = decide_modes(g, x, tau, extra)
        if left <= 1e-12 * dt:
            return x
    return _rk4(g, x, tau, left, modes, (qdd, thdd), extra)


def mode_at(g: Gear, x: State12, stiffness_extra: float = 0.0) -> float:
    """The fastest mode (rad/s) at x's pose, bounded from above: each compliant joint's two-mass
    omega^2 = K (1/J + 1/J_l) with J_l the link's inertia there (the yaw's M_l11; for the shoulder and
    the elbow the smallest eigenvalue of M_l's 2x2 block, which their coupling can bring a joint down
    to), and a stiffness on the links (the simulated arm's stops) over the smallest of those."""
    t = terms(g.k_link, x[1], x[2])
    half = 0.5 * (t.m22 + t.m33)
    low = half - math.sqrt((0.5 * (t.m22 - t.m33)) ** 2 + t.m23 * t.m23)
    jl = (t.m11, low, low)
    p = g.arm
    w2 = stiffness_extra / min(t.m11, low) if stiffness_extra > 0.0 else 0.0
    for j in g.joints:
        w2 = max(w2, p.stiffness[j] * (1.0 / p.rotor_inertia[j] + 1.0 / jl[j]))
    return math.sqrt(w2)


def hold(
    g: Gear,
    x: State12,
    tau: Vec3,
    dt: float,
    n: int = 1,
    extra: Extra | None = None,
    stiffness_extra: float = 0.0,
) -> State12:
    """Advance n steps of dt with tau held on the motors and ``extra(q, qd)`` on the links (the external
    disturbances, the stops: a push on a link acts beyond its gear), each step in substeps of at most
    MODE_STEP / the fastest mode at its pose (``stiffness_extra``: the stiffest such torque, N m/rad)."""
    for _ in range(n):
        sub = max(1, math.ceil(dt * mode_at(g, x, stiffness_extra) / MODE_STEP - 1e-9))
        h = dt / sub
        for _ in range(sub):
            x = step(g, x, tau, h, extra)
    return x
