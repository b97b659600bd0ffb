"""Hybrid exponential/power reaching law (eqs. 26-27, 29; CHOSEN form), per joint, on floats.

tau_sw = -mu1 k1 s - k2 (mu1 + mu2 |s|^z) * phi(s), where phi is sgn (eq. 27) or Imp-fal (eq. 29).
"""

from __future__ import annotations


def hybrid(s: float, phi: float, mu1: float, mu2: float, k1: float, k2: float, z: float) -> float:
    """The switching torque of eq. 27 / 29, given phi = sgn(s) or Impfal(s)."""
    return -mu1 * k1 * s - k2 * (mu1 + mu2 * abs(s) ** z) * phi
