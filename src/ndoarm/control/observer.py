"""Nonlinear disturbance observer, acceleration-free form (eqs. 5-8), with a discretization that is stable
at the loop rate for any positive gain (docs/controller.md decision 2).

Continuous law (eq. 8):   Z' = -D_NL (Z - w),  w = C0 qd + G0 - tau - p(qd),  D_hat = Z + p(qd)
with p(qd) = lam * L * qd and D_NL = lam * L * M0^-1 (eq. 7). L is the unit lower-triangular matrix
(FOUND) or the identity (CHOSEN option "diagonal"). Equivalently D_hat' = D_NL (D - D_hat) (eq. 5).

Discrete update (CHOSEN, eq. 8d in docs/controller.md): between two samples, with D_NL frozen and D
held, eq. 5 has the exact solution D_hat+ = D_hat + (I - exp(-X)) (D_bar - D_hat), X = T D_NL, where
D_bar = M0 (qd+ - qd)/T + C0 qd + G0 - tau is the disturbance the interval's velocity change implies.
M0 cancels out of X D_bar (X M0 (qd+ - qd)/T = lam L (qd+ - qd)): no acceleration and no M0 inverse
of a difference is needed, which is the point of eq. 8. exp(-X) is replaced by its (1,2) Pade
approximant R(X) = (I + 2X/3 + X^2/6)^-1 (I - X/3) (2-stage Radau IIA), so
I - R = (I + 2X/3 + X^2/6)^-1 (X + X^2/6): third order (matches the exact decay to ~1e-5 at
lam*T ~ 0.3), L-stable (R -> 0 as X grows: D_hat becomes the one-interval estimate D_bar). Explicit
Euler of eq. 8 is the same formula with I - R replaced by X: it diverges once lam*T > 2, and freezing w
over the sample (the naive "exact" Z update) amplifies the velocity increment by X instead of I - R.

Everything is written on floats with the block structure of M0 (scalar M11 plus a 2x2 block), which
makes D_NL block lower triangular: the solve is one division and one 2x2 solve.
"""

from __future__ import annotations

import numpy as np

from ndoarm.control.model import ArmParams, Terms, Vec3


class NDO:
    """The observer state and its two updates: ``update`` (discrete, the daemon's) and ``derivative``
    (continuous, for the offline simulator's ODE right-hand side). The state is Z of eq. 8."""

    __slots__ = ("h1", "h2", "h3", "lam", "lower", "primed", "v1", "v2", "v3", "z1", "z2", "z3")

    def __init__(self, gain: float, structure: str = "lower-triangular") -> None:
        if not gain > 0.0:
            raise ValueError(f"observer gain must be > 0, got {gain!r}")
        if structure not in ("lower-triangular", "diagonal"):
            raise ValueError(
                f"observer structure must be 'lower-triangular' or 'diagonal', got {structure!r}"
            )
        self.lam = float(gain)
        self.lower = structure == "lower-triangular"
        self.reset()

    # eq. 7: p(qd) = lam L qd
    def p(self, qd: Vec3) -> Vec3:
        lam = self.lam
        if self.lower:
            a = qd[0]
            b = a + qd[1]
            return (lam * a, lam * b, lam * (b + qd[2]))
        return (lam * qd[0], lam * qd[1], lam * qd[2])

    def reset(self, qd: Vec3 = (0.0, 0.0, 0.0), dhat: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """Set Z so that D_hat = dhat at velocity qd (eq. 6: Z = D_hat - p), and forget the previous
        sample (the next ``update`` only records its sample)."""
        p = self.p(qd)
        self.z1, self.z2, self.z3 = dhat[0] - p[0], dhat[1] - p[1], dhat[2] - p[2]
        self.v1, self.v2, self.v3 = qd
        self.h1 = self.h2 = self.h3 = 0.0
        self.primed = False

    @property
    def z(self) -> Vec3:
        return (self.z1, self.z2, self.z3)

    def shift(self, joint: int, delta: float) -> None:
        """Move the estimate of one joint by delta (Z; docs/controller.md 8k)."""
        name = ("z1", "z2", "z3")[joint]
        setattr(self, name, getattr(self, name) + delta)

    def estimate(self, qd: Vec3) -> Vec3:
        """D_hat = Z + p(qd) (eq. 8)."""
        p = self.p(qd)
        return (self.z1 + p[0], self.z2 + p[1], self.z3 + p[2])

    def _lminv_rows(self, t: Terms) -> tuple[float, float, float, float, float, float, float]:
        """L M0^-1 = [[x,0,0],[u2,y22,y23],[u3,y32,y33]] (block lower triangular)."""
        det = t.m22 * t.m33 - t.m23 * t.m23
        n22 = t.m33 / det
        n23 = -t.m23 / det
        n33 = t.m22 / det
        x = 1.0 / t.m11
        if self.lower:
            return x, x, n22, n23, x, n22 + n23, n23 + n33
        return x, 0.0, n22, n23, 0.0, n23, n33

    def rebase(self, t: Terms, cqd: Vec3, qd: Vec3) -> None:
        """The model changed (a payload taken, 8q): the last sample's C0 qd + G0 again, on the new terms
        t at that sample (``qd`` is that sample's, as stored), so the next interval closes on one model."""
        self.h1, self.h2, self.h3 = cqd[0], cqd[1] + t.G2, cqd[2] + t.G3

    def update(self, t: Terms, cqd: Vec3, qd: Vec3, tau: Vec3, dt: float) -> None:
        """Take a new sample (nominal terms t, C0(q,qd) qd and the velocity qd at it) and advance the
        estimate over the interval since the previous sample, during which ``tau`` acted (eq. 8d)."""
        h1, h2, h3 = cqd[0], cqd[1] + t.G2, cqd[2] + t.G3  # C0 qd + G0 at this sample
        if not self.primed:
            self.primed = True
        else:
            lam = self.lam
            pv = (self.v1, self.v2, self.v3)
            d1, d2, d3 = self.estimate(pv)  # D_hat at the previous sample
            # r = C0 qd + G0 - tau - D_hat at the previous sample (the M0 dqd/T part is added below)
            r1, r2, r3 = self.h1 - tau[0] - d1, self.h2 - tau[1] - d2, self.h3 - tau[2] - d3
            x, u2, y22, y23, u3, y32, y33 = self._lminv_rows(t)
            k = lam * dt
            x *= k
            u2 *= k
            y22 *= k
            y23 *= k
            u3 *= k
            y32 *= k
            y33 *= k
            # X r_full = X r + lam L (qd - qd_prev)   (M0 cancels: acceleration-free)
            e1, e2, e3 = qd[0] - pv[0], qd[1] - pv[1], qd[2] - pv[2]
            if self.lower:
                e2 += e1
                e3 += e2
            a1 = x * r1 + lam * e1
            a2 = u2 * r1 + y22 * r2 + y23 * r3 + lam * e2
            a3 = u3 * r1 + y32 * r2 + y33 * r3 + lam * e3
            # v = (X + X^2/6) r_full = a + X a / 6
            c6 = 1.0 / 6.0
            b1 = a1 + c6 * (x * a1)
            b2 = a2 + c6 * (u2 * a1 + y22 * a2 + y23 * a3)
            b3 = a3 + c6 * (u3 * a1 + y32 * a2 + y33 * a3)
            # P = I + 2X/3 + X^2/6 (block lower triangular); solve P y = v
            c23 = 2.0 / 3.0
            s21 = u2 * x + y22 * u2 + y23 * u3
            s31 = u3 * x + y32 * u2 + y33 * u3
            g1 = b1 / (1.0 + c23 * x + c6 * x * x)
            g2 = b2 - (c23 * u2 + c6 * s21) * g1
            g3 = b3 - (c23 * u3 + c6 * s31) * g1
            p22 = 1.0 + c23 * y22 + c6 * (y22 * y22 + y23 * y32)
            p23 = c23 * y23 + c6 * (y22 * y23 + y23 * y33)
            p32 = c23 * y32 + c6 * (y32 * y22 + y33 * y32)
            p33 = 1.0 + c23 * y33 + c6 * (y32 * y23 + y33 * y33)
            det = p22 * p33 - p23 * p32
            # D_hat+ = D_hat + (I - R) (D_bar - D_hat); store Z+ = D_hat+ - p(qd)
            p = self.p(qd)
            self.z1 = d1 + g1 - p[0]
            self.z2 = d2 + (p33 * g2 - p23 * g3) / det - p[1]
            self.z3 = d3 + (p22 * g3 - p32 * g2) / det - p[2]
        self.v1, self.v2, self.v3 = qd
        self.h1, self.h2, self.h3 = h1, h2, h3

    def derivative(self, t: Terms, cqd: Vec3, qd: Vec3, tau: Vec3, z: Vec3) -> Vec3:
        """Z' = -D_NL (Z - w) (eq. 8) at observer state z, for integration inside an ODE."""
        p = self.p(qd)
        w1 = cqd[0] - tau[0] - p[0]
        w2 = cqd[1] + t.G2 - tau[1] - p[1]
        w3 = cqd[2] + t.G3 - tau[2] - p[2]
        r1, r2, r3 = z[0] - w1, z[1] - w2, z[2] - w3
        x, u2, y22, y23, u3, y32, y33 = self._lminv_rows(t)
        lam = self.lam
        return (
            -lam * x * r1,
            -lam * (u2 * r1 + y22 * r2 + y23 * r3),
            -lam * (u3 * r1 + y32 * r2 + y33 * r3),
        )


def gain_matrix(params_nominal: ArmParams, gain: float, structure: str, q: Vec3) -> np.ndarray:
    """D_NL(q) = lam L M0(q)^-1 (eq. 7), as a numpy array (analysis and config validation)."""
    from ndoarm.control.model import mass_matrix

    L = np.tril(np.ones((3, 3))) if structure == "lower-triangular" else np.eye(3)
    return gain * L @ np.linalg.inv(mass_matrix(params_nominal, q))


def eigenvalue_range(
    params_nominal: ArmParams, gain: float, structure: str, n: int = 400, seed: int = 0
) -> tuple[float, float, float]:
    """(min Re, max Re, max |Im|) of the eigenvalues of D_NL over random q: what config validation
    reports against the sample rate (decision 2)."""
    rng = np.random.default_rng(seed)
    lo, hi, im = np.inf, 0.0, 0.0
    for _ in range(n):
        q = tuple(rng.uniform(-np.pi, np.pi, 3))
        ev = np.linalg.eigvals(gain_matrix(params_nominal, gain, structure, q))
        lo = min(lo, float(ev.real.min()))
        hi = max(hi, float(ev.real.max()))
        im = max(im, float(np.abs(ev.imag).max()))
    return lo, hi, im
