"""Rigid-body model of the yaw-pitch-pitch 3-DOF arm (docs/controller.md section 2.1).

Pure, no IO. The closed forms are written once, on floats, in :func:`terms`; the numpy public functions
(:func:`mass_matrix`, ...) are built from them; the 1 kHz controller calls the float forms (numpy: ~1 us
a call on 3x3 data, as much as the whole float form).

Conventions: q1 base yaw about the vertical axis, q2 shoulder pitch from the horizontal, q3 elbow pitch
relative to link 2. Links 2 and 3 are uniform slender rods. Per-joint rotor (armature) inertia, already
reflected through the gearbox, is added to the diagonal of M (CHOSEN: the standard armature model; it
adds nothing to C or G because it is constant).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

Vec3 = tuple[float, float, float]


def bump(a: Vec3, j: int, d: float) -> Vec3:
    """a with d added to its joint j."""
    return (a[0] + d, a[1], a[2]) if j == 0 else (a[0], a[1] + d, a[2]) if j == 1 else (a[0], a[1], a[2] + d)


_cos = math.cos
_IMPERFECT = ("static_ratio", "stribeck_velocity", "ripple", "ripple_cycles", "stiffness", "gear_damping")
_IMPERFECT += ("backlash",)
_sin = math.sin


@dataclass(frozen=True, slots=True)
class ArmParams:
    """Physical parameters of the arm. Units: kg, m, kg*m^2, m/s^2, N*m*s/rad, N*m."""

    link_masses: Vec3  # m1 (column: enters only through yaw_inertia), m2, m3
    link_lengths: Vec3  # l1 (unused by the dynamics with a vertical yaw axis), l2, l3
    yaw_inertia: float  # I1: link 1 (and what turns with it) about the yaw axis
    gravity: float = 9.8
    rotor_inertia: Vec3 = (0.0, 0.0, 0.0)  # reflected armature inertia per joint, added to diag(M)
    viscous: Vec3 = (0.0, 0.0, 0.0)  # eta_f, N*m*s/rad (section 2.3)
    coulomb: Vec3 = (0.0, 0.0, 0.0)  # mu_f, N*m (section 2.3)
    payload_mass: float = 0.0  # kg, point mass at the tip of link 3 (CHOSEN model of a payload)
    # the true plant's imperfections (docs/controller.md 2.3b, 2.3c; none by default); not part of the model
    static_ratio: Vec3 = (1.0, 1.0, 1.0)  # F_s / F_c: static friction above Coulomb (Stribeck, 2.3b)
    stribeck_velocity: Vec3 = (0.02, 0.02, 0.02)  # v_s, rad/s: how fast F_s falls to F_c (2.3b)
    ripple: Vec3 = (0.0, 0.0, 0.0)  # N m, the amplitude of the position-dependent torque ripple (2.3c)
    ripple_cycles: Vec3 = (0.0, 0.0, 0.0)  # its periods per joint revolution (2.3c)
    stiffness: Vec3 = (0.0, 0.0, 0.0)  # N m/rad, a compliant joint's gear between rotor and link (2.3d)
    gear_damping: Vec3 = (0.0, 0.0, 0.0)  # N m s/rad, that gear's damping (2.3d; 0 stiffness: rigid)
    backlash: Vec3 = (0.0, 0.0, 0.0)  # rad, the gear's play (2.3e): its spring acts beyond +-half of it

    def __post_init__(self) -> None:
        least = {"static_ratio": 1.0, "stribeck_velocity": 1e-12}  # the rest: non-negative
        for name in ("link_masses", "link_lengths", "rotor_inertia", "viscous", "coulomb", *_IMPERFECT):
            v, lo = getattr(self, name), least.get(name, 0.0)
            if len(v) != 3 or not all(math.isfinite(x) and x >= lo for x in v):
                raise ValueError(f"ArmParams.{name} must be 3 finite numbers >= {lo:g}, got {v!r}")
        if not (math.isfinite(self.yaw_inertia) and self.yaw_inertia >= 0.0):
            raise ValueError(f"ArmParams.yaw_inertia must be finite and >= 0, got {self.yaw_inertia!r}")
        if self.yaw_inertia + self.rotor_inertia[0] <= 0.0:
            raise ValueError("ArmParams: yaw_inertia + rotor_inertia[0] must be > 0 (M11 would be singular)")
        if any((k <= 0.0 < b) or (k > 0.0 and r <= 0.0) for k, b, r in zip(*self._gear, strict=True)):
            raise ValueError("ArmParams: play needs a gear stiffness, a stiffness a rotor_inertia (2.3d-e)")
        if self.link_masses[2] <= 0.0 or self.link_lengths[2] <= 0.0:
            raise ValueError("ArmParams: link 3 needs a positive mass and length (M33 would be singular)")
        if not (math.isfinite(self.payload_mass) and self.payload_mass >= 0.0):
            raise ValueError(f"ArmParams.payload_mass must be finite and >= 0, got {self.payload_mass!r}")
        if not math.isfinite(self.gravity):
            raise ValueError(f"ArmParams.gravity must be finite, got {self.gravity!r}")

    _gear = property(lambda self: (self.stiffness, self.backlash, self.rotor_inertia))

    @property
    def static(self) -> Vec3:
        """F_s per joint: the static friction level, F_c x static_ratio (eq. 2.3a, 2.3b)."""
        c, r = self.coulomb, self.static_ratio
        return (c[0] * r[0], c[1] * r[1], c[2] * r[2])

    def scaled(self, hbar: float) -> ArmParams:
        """The nominal model M0 = hbar*M, C0 = hbar*C, G0 = hbar*G (eq. 2): every mass and inertia
        scaled by hbar. Friction is not part of the nominal model (it is in D, eq. 3)."""
        if not (math.isfinite(hbar) and hbar > 0.0):
            raise ValueError(f"hbar must be finite and > 0, got {hbar!r}")
        m = self.link_masses
        r = self.rotor_inertia
        return replace(
            self,
            link_masses=(m[0] * hbar, m[1] * hbar, m[2] * hbar),
            yaw_inertia=self.yaw_inertia * hbar,
            rotor_inertia=(r[0] * hbar, r[1] * hbar, r[2] * hbar),
            payload_mass=self.payload_mass * hbar,
            static_ratio=(1.0, 1.0, 1.0),
            **dict.fromkeys(
                ("viscous", "coulomb", "ripple", "stiffness", "gear_damping", "backlash"), (0.0,) * 3
            ),
        )


class Consts(NamedTuple):
    """Configuration-dependent constants of the closed forms, computed once per ArmParams."""

    I1: float  # yaw inertia + rotor 1
    a: float  # (m2/3 + m3) l2^2
    b: float  # m3 l2 l3
    c: float  # m3 l3^2 / 3
    r2: float  # rotor 2
    r3: float  # rotor 3
    g2: float  # g (m2/2 + m3) l2
    g3: float  # g m3 l3 / 2


def consts(p: ArmParams) -> Consts:
    """A tip payload m_p enters exactly like link 3 with its mass at l3 and no inertia of its own:
    a += m_p l2^2, b += 2 m_p l2 l3, c += m_p l3^2, g2 += g m_p l2, g3 += g m_p l3."""
    _, m2, m3 = p.link_masses
    _, l2, l3 = p.link_lengths
    g = p.gravity
    mp = p.payload_mass
    return Consts(
        I1=p.yaw_inertia + p.rotor_inertia[0],
        a=(m2 / 3.0 + m3 + mp) * l2 * l2,
        b=(m3 + 2.0 * mp) * l2 * l3,
        c=(m3 / 3.0 + mp) * l3 * l3,
        r2=p.rotor_inertia[1],
        r3=p.rotor_inertia[2],
        g2=g * (m2 / 2.0 + m3 + mp) * l2,
        g3=g * (m3 / 2.0 + mp) * l3,
    )


class Terms(NamedTuple):
    """Configuration- and q-dependent terms: M's four distinct entries, the partial derivatives of M11,
    the Coriolis factor (b/2) sin q3, and G."""

    m11: float
    m22: float
    m23: float
    m33: float
    d2: float  # dM11/dq2
    d3: float  # dM11/dq3
    hb: float  # (b/2) sin q3
    G2: float
    G3: float


_new_terms = tuple.__new__  # Terms(...) without the keyword call


def terms(k: Consts, q2: float, q3: float) -> Terms:
    """All q-dependent terms of M, C and G (section 2.1). M is block diagonal: M12 = M13 = 0.
    (Built positionally through tuple.__new__: the controller calls this twice a step.)"""
    c2 = _cos(q2)
    s2 = _sin(q2)
    q23 = q2 + q3
    c23 = _cos(q23)
    s23 = _sin(q23)
    c3 = _cos(q3)
    I1, a, b, c, r2, r3, g2, g3 = k
    cs23 = c * c23 * s23
    return _new_terms(
        Terms,
        (
            I1 + a * c2 * c2 + b * c2 * c23 + c * c23 * c23,  # m11
            a + c + b * c3 + r2,  # m22
            c + 0.5 * b * c3,  # m23
            c + r3,  # m33
            # d2 = -a sin 2q2 - b sin(2q2+q3) - c sin(2q2+2q3); d3 = -b c2 sin(q2+q3) - c sin(2q2+2q3)
            -2.0 * a * c2 * s2 - b * (s2 * c23 + c2 * s23) - 2.0 * cs23,  # d2
            -b * c2 * s23 - 2.0 * cs23,  # d3
            0.5 * b * _sin(q3),  # hb
            g2 * c2 + g3 * c23,  # G2
            g3 * c23,  # G3
        ),
    )


def terms_cqd(k: Consts, q2: float, q3: float, qd: Vec3) -> tuple[Terms, Vec3]:
    """``terms(k, q2, q3)`` and ``coriolis_times`` of them with qd, qd, in one call (the controller's
    every step, twice): the same expressions, bit for bit (tests/test_hot_path.py)."""
    c2 = _cos(q2)
    s2 = _sin(q2)
    q23 = q2 + q3
    c23 = _cos(q23)
    s23 = _sin(q23)
    c3 = _cos(q3)
    I1, a, b, c, r2, r3, g2, g3 = k
    cs23 = c * c23 * s23
    d2 = -2.0 * a * c2 * s2 - b * (s2 * c23 + c2 * s23) - 2.0 * cs23
    d3 = -b * c2 * s23 - 2.0 * cs23
    hb = 0.5 * b * _sin(q3)
    t = _new_terms(
        Terms,
        (
            I1 + a * c2 * c2 + b * c2 * c23 + c * c23 * c23,
            a + c + b * c3 + r2,
            c + 0.5 * b * c3,
            c + r3,
            d2,
            d3,
            hb,
            g2 * c2 + g3 * c23,
            g3 * c23,
        ),
    )
    v1, v2, v3 = qd
    return t, (
        0.5 * (d2 * v2 + d3 * v3) * v1 + 0.5 * v1 * (d2 * v2 + d3 * v3),
        -0.5 * d2 * v1 * v1 - hb * v3 * v2 - hb * (v2 + v3) * v3,
        -0.5 * d3 * v1 * v1 + hb * v2 * v2,
    )


def coriolis_times(t: Terms, qd: Vec3, v: Vec3) -> Vec3:
    """C(q, qd) @ v with the Christoffel-form C of section 2.1, on floats."""
    qd1, qd2, qd3 = qd
    v1, v2, v3 = v
    d2, d3, hb = t.d2, t.d3, t.hb
    return (
        0.5 * (d2 * qd2 + d3 * qd3) * v1 + 0.5 * qd1 * (d2 * v2 + d3 * v3),
        -0.5 * d2 * qd1 * v1 - hb * qd3 * v2 - hb * (qd2 + qd3) * v3,
        -0.5 * d3 * qd1 * v1 + hb * qd2 * v2,
    )


def solve_mass(t: Terms, f: Vec3) -> Vec3:
    """M(q)^-1 f, using M's block-diagonal structure (a scalar and a 2x2 symmetric block)."""
    m22, m23, m33 = t.m22, t.m23, t.m33
    det = m22 * m33 - m23 * m23
    f2, f3 = f[1], f[2]
    return (f[0] / t.m11, (m33 * f2 - m23 * f3) / det, (m22 * f3 - m23 * f2) / det)


def mass_times(t: Terms, v: Vec3) -> Vec3:
    """M(q) @ v on floats."""
    return (t.m11 * v[0], t.m22 * v[1] + t.m23 * v[2], t.m23 * v[1] + t.m33 * v[2])


def friction_torque(p: ArmParams, qd: Vec3) -> Vec3:
    """Viscous + Coulomb joint friction F_d(qd) = eta_f*qd + mu_f*sgn(qd) (section 2.3), on floats."""
    eta = p.viscous
    mu = p.coulomb
    return (
        eta[0] * qd[0] + _coul(mu[0], qd[0]),
        eta[1] * qd[1] + _coul(mu[1], qd[1]),
        eta[2] * qd[2] + _coul(mu[2], qd[2]),
    )


def forward_dynamics(p: ArmParams, k: Consts, q: Vec3, qd: Vec3, tau: Vec3) -> Vec3:
    """qdd of the true plant M qdd + C qd + G + F_d(qd) = tau (eqs. 1-2 with tau_d folded into tau).

    The plant integrator's hot path (4 calls per RK4 step, 10^5 steps per simulated second at 10 kHz),
    so the closed forms of :func:`terms` and :func:`coriolis_times` are fused here on locals;
    tests/test_model.py checks it against M^-1 (tau - C qd - G - F) built from the public functions.
    """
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
    v1, v2, v3 = qd
    eta = p.viscous
    mu = p.coulomb
    g3 = k.g3 * c23
    # f = tau - C qd - G - F_d
    f1 = tau[0] - v1 * (d2 * v2 + d3 * v3) - eta[0] * v1 - _coul(mu[0], v1)
    f2 = tau[1] + 0.5 * d2 * v1 * v1 + hb * (2.0 * v2 + v3) * v3 - k.g2 * c2 - g3
    f2 = f2 - eta[1] * v2 - _coul(mu[1], v2)  # (the same order of operations as one expression)
    f3 = tau[2] + 0.5 * d3 * v1 * v1 - hb * v2 * v2 - g3 - eta[2] * v3 - _coul(mu[2], v3)
    det = m22 * m33 - m23 * m23
    return (f1 / m11, (m33 * f2 - m23 * f3) / det, (m22 * f3 - m23 * f2) / det)


def _coul(mu: float, v: float) -> float:
    return mu if v > 0.0 else (-mu if v < 0.0 else 0.0)


# --- numpy public API (tests, offline analysis, config validation; not the 1 kHz path) -------------


def _as3(x: object, name: str) -> Vec3:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"{name} must have 3 elements, got shape {np.shape(x)}")
    return (float(a[0]), float(a[1]), float(a[2]))


def mass_matrix(params: ArmParams, q: object) -> np.ndarray:
    """M(q), 3x3, symmetric positive definite."""
    qq = _as3(q, "q")
    t = terms(consts(params), qq[1], qq[2])
    return np.array([[t.m11, 0.0, 0.0], [0.0, t.m22, t.m23], [0.0, t.m23, t.m33]])


def coriolis_matrix(params: ArmParams, q: object, qd: object) -> np.ndarray:
    """C(q, qd), 3x3, Christoffel form (so Mdot - 2C is skew-symmetric)."""
    qq = _as3(q, "q")
    v = _as3(qd, "qd")
    t = terms(consts(params), qq[1], qq[2])
    d2, d3, hb = t.d2, t.d3, t.hb
    return np.array(
        [
            [0.5 * (d2 * v[1] + d3 * v[2]), 0.5 * d2 * v[0], 0.5 * d3 * v[0]],
            [-0.5 * d2 * v[0], -hb * v[2], -hb * (v[1] + v[2])],
            [-0.5 * d3 * v[0], hb * v[1], 0.0],
        ]
    )


def gravity(params: ArmParams, q: object) -> np.ndarray:
    """G(q), 3."""
    qq = _as3(q, "q")
    t = terms(consts(params), qq[1], qq[2])
    return np.array([0.0, t.G2, t.G3])


def friction(params: ArmParams, qd: object) -> np.ndarray:
    """F_d(qd) = eta_f*qd + mu_f*sgn(qd), 3."""
    return np.array(friction_torque(params, _as3(qd, "qd")))


def potential_energy(params: ArmParams, q: object) -> float:
    """Gravitational potential energy (zero with both pitch links horizontal); G = dU/dq."""
    qq = _as3(q, "q")
    _, m2, m3 = params.link_masses
    _, l2, l3 = params.link_lengths
    h2 = 0.5 * l2 * math.sin(qq[1])
    h3 = l2 * math.sin(qq[1]) + 0.5 * l3 * math.sin(qq[1] + qq[2])
    hp = l2 * math.sin(qq[1]) + l3 * math.sin(qq[1] + qq[2])
    return params.gravity * (m2 * h2 + m3 * h3 + params.payload_mass * hp)


def kinetic_energy(params: ArmParams, q: object, qd: object) -> float:
    v = np.array(_as3(qd, "qd"))
    return 0.5 * float(v @ mass_matrix(params, q) @ v)
