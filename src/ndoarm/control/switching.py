"""Switching functions: sgn, Han's fal, and the improved fal (Imp-fal, eq. 28). Scalar, pure."""

from __future__ import annotations

import math
from dataclasses import dataclass


def sgn(x: float) -> float:
    """Signum with sgn(0) = 0."""
    return 1.0 if x > 0.0 else (-1.0 if x < 0.0 else 0.0)


def fal(x: float, alpha: float, delta: float) -> float:
    """Han's fal (FOUND, controller.md section 0): x / delta^(1-alpha) for |x| <= delta,
    else |x|^alpha sgn(x)."""
    ax = abs(x)
    if ax <= delta:
        return x / delta ** (1.0 - alpha)
    return math.copysign(ax**alpha, x)


@dataclass(frozen=True, slots=True)
class ImpFal:
    """Imp-fal (eq. 28, CHOSEN form). Three zones, odd, continuous and monotone:

    f1 s / c^(1-b)                  for |s| <= c      (linear: no chattering near s = 0)
    f1 |s|^b sgn(s)                 for c < |s| <= d  (fal power zone; smaller b = more nonlinear)
    [f1 d^b + f2 (|s| - d)] sgn(s)  for |s| > d       (gain strengthened beyond the threshold d)
    """

    b: float
    c: float
    d: float
    f1: float
    f2: float

    def __post_init__(self) -> None:
        if not (0.0 < self.b <= 1.0 and 0.0 < self.c < self.d and self.f1 > 0.0 and self.f2 >= 0.0):
            raise ValueError(f"ImpFal needs 0 < b <= 1, 0 < c < d, f1 > 0, f2 >= 0, got {self}")

    def __call__(self, s: float) -> float:
        a = abs(s)
        if a <= self.c:
            return self.f1 * s / self.c ** (1.0 - self.b)
        if a <= self.d:
            return math.copysign(self.f1 * a**self.b, s)
        return math.copysign(self.f1 * self.d**self.b + self.f2 * (a - self.d), s)
