"""Eq. 8p of docs/controller.md: backlash compensation. A motor's encoder is on its rotor; with play b_j
in the gear (2.3e) the link sits b_j / 2 behind the rotor on the flank that carries the load. The law is
given the link's angle as the model expects it: theta_j - (b_j / 2) tanh(tau_l,j / band_j), tau_l the
torque the link needs by the model along the reference (M0 qdd_d + C0 qd + G0): from the reference, so
the flank does not switch on the feedback's noise. Pure."""

from __future__ import annotations

import math

from ndoarm.control.model import Terms, Vec3

_tanh = math.tanh


class BacklashComp:
    def __init__(self, play: Vec3, band: Vec3) -> None:
        self.h = (0.5 * play[0], 0.5 * play[1], 0.5 * play[2])
        self.band = band

    def link(self, q: Vec3, t: Terms, cqd: Vec3, qdd_ref: Vec3) -> Vec3:
        """The link angles behind the rotors' q (eq. 8p); t and cqd: the model's terms and C0 qd at q."""
        a1, a2, a3 = qdd_ref
        h, b = self.h, self.band
        tl1 = t.m11 * a1 + cqd[0]
        tl2 = t.m22 * a2 + t.m23 * a3 + cqd[1] + t.G2
        tl3 = t.m23 * a2 + t.m33 * a3 + cqd[2] + t.G3
        return (
            q[0] - h[0] * _tanh(tl1 / b[0]),
            q[1] - h[1] * _tanh(tl2 / b[1]),
            q[2] - h[2] * _tanh(tl3 / b[2]),
        )
