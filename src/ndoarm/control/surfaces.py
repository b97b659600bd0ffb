"""Sliding surfaces, per joint, on floats (pure). Each returns what its control law needs.

e = q - q_d, ed = qd - qd_d (eq. 15, sign CHOSEN).
"""

from __future__ import annotations

import math


def gftsm(e: float, ed: float, qd_d: float, qdd_d: float, alpha: float, beta: float, r: float, eps: float):
    """Global fast terminal sliding surface (eq. 21) with the consistent backstepping reference (eq. 18,
    CHOSEN consistent variant): qd_r = qd_d - alpha e - beta |e|^r sgn(e), s = qd - qd_r,
    qdd_r = qdd_d - alpha ed - beta r |e|_eps^(r-1) ed (from eq. 22), with |e| floored at eps
    (decision 3) so that the torque stays finite as e -> 0 with ed != 0.

    Returns (s, qd_r, qdd_r); r = o/p < 1.
    """
    ae = abs(e)
    sig = math.copysign(ae**r, e) if ae > 0.0 else 0.0
    qd_r = qd_d - alpha * e - beta * sig
    s = ed + alpha * e + beta * sig
    aef = ae if ae > eps else eps
    qdd_r = qdd_d - alpha * ed - beta * r * aef ** (r - 1.0) * ed
    return s, qd_r, qdd_r


def linear(e: float, ed: float, lam: float) -> float:
    """Linear surface s = ed + lam e (controller.md 2.4, NDO-LSMC)."""
    return ed + lam * e


def nftsm(e: float, ed: float, alpha: float, beta: float, gamma: float, pq: float):
    """Nonsingular fast terminal surface s = e + alpha |e|^gamma sgn(e) + beta |ed|^(p/q) sgn(ed)
    (controller.md 2.4), and the equivalent-acceleration correction
    (q/(beta p)) |ed|^(2-p/q) sgn(ed) (1 + alpha gamma |e|^(gamma-1)). Returns (s, correction)."""
    ae = abs(e)
    aed = abs(ed)
    s = e + alpha * math.copysign(ae**gamma, e) + beta * math.copysign(aed**pq, ed)
    corr = math.copysign(aed ** (2.0 - pq), ed) * (1.0 + alpha * gamma * ae ** (gamma - 1.0)) / (beta * pq)
    return s, corr
