"""Eq. 8o of docs/controller.md: a notch filter per joint on the commanded torque at a compliant joint's
gear mode (what servo drives do against a mechanical resonance), so that the loop's gain at the mode
stays below one whatever the law's gain is there. A biquad (the bilinear transform's notch, frequency
pre-warped: Bristow-Johnson's cookbook form) in transposed direct form II, on floats. Pure."""

from __future__ import annotations

import math

from ndoarm.control.model import Vec3


def coefficients(frequency_hz: float, q: float, period: float) -> tuple[float, float, float, float, float]:
    """(b0, b1, b2, a1, a2), normalised by a0, of the notch at frequency_hz with quality q (eq. 8o):
    H(z) = (1 - 2 cos w0 z^-1 + z^-2) / ((1 + al) - 2 cos w0 z^-1 + (1 - al) z^-2), w0 = 2 pi f T,
    al = sin w0 / (2 q)."""
    w0 = 2.0 * math.pi * frequency_hz * period
    c, al = math.cos(w0), math.sin(w0) / (2.0 * q)
    a0 = 1.0 + al
    return 1.0 / a0, -2.0 * c / a0, 1.0 / a0, -2.0 * c / a0, (1.0 - al) / a0


def gain(frequency_hz: float, q: float, period: float, f: float) -> float:
    """|H| at frequency f (the filter's magnitude; docs/controller.md 8o's margin)."""
    b0, b1, b2, a1, a2 = coefficients(frequency_hz, q, period)
    z = complex(math.cos(2.0 * math.pi * f * period), -math.sin(2.0 * math.pi * f * period))  # z^-1
    return abs((b0 + b1 * z + b2 * z * z) / (1.0 + a1 * z + a2 * z * z))


class Notch:
    """The three joints' notches (a joint with frequency 0 passes its torque unchanged)."""

    def __init__(self, frequency_hz: Vec3, q: Vec3, period: float) -> None:
        self.on = tuple(f > 0.0 for f in frequency_hz)
        self.c = [
            coefficients(f, qq, period) if f > 0.0 else (1.0, 0.0, 0.0, 0.0, 0.0)
            for f, qq in zip(frequency_hz, q, strict=True)
        ]
        self.s1 = [0.0, 0.0, 0.0]
        self.s2 = [0.0, 0.0, 0.0]

    def reset(self, tau: Vec3) -> None:
        """Start at rest at the torque tau (its DC gain is one: the states of a constant input)."""
        for j in (0, 1, 2):
            _, b1, b2, a1, a2 = self.c[j]
            x = tau[j]
            self.s2[j] = b2 * x - a2 * x
            self.s1[j] = b1 * x - a1 * x + self.s2[j]

    def __call__(self, tau: Vec3) -> Vec3:
        out = [tau[0], tau[1], tau[2]]
        s1, s2 = self.s1, self.s2
        for j in (0, 1, 2):
            if self.on[j]:
                b0, b1, b2, a1, a2 = self.c[j]
                x = tau[j]
                y = b0 * x + s1[j]
                s1[j] = b1 * x - a1 * y + s2[j]
                s2[j] = b2 * x - a2 * y
                out[j] = y
        return (out[0], out[1], out[2])
