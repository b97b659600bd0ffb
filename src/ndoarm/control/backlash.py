"""Eq. 8p of docs/controller.md: backlash compensation. A motor's encoder is on its rotor; with play b_j
in the gear (2.3e) the link sits b_j / 2 behind the rotor on the flank that carries the load. The law is
given the link's angle as the model expects it: theta_j - (b_j / 2) tanh(tau_l,j / band_j), tau_l the
torque the link needs by the model along the reference (M0 qdd_d + C0 qd + G0): from the reference, so
the flank does not switch on the feedback's noise.

A flank change is a time the teeth part, cross the play and strike: the observer's estimate then carries
what the rigid model cannot explain, and the payload estimate (8q) must not learn it. ``settled`` says
whether every joint with play has stayed on its flank for PLAY_HOLD_S. Pure apart from that count."""

from __future__ import annotations

import math

from ndoarm.control.model import Terms, Vec3

_tanh = math.tanh

PLAY_HOLD_S = 0.1  # CHOSEN: how long after a flank change a joint counts as in its play (the teeth
# cross, strike and ring out; 20 of the observer's time constants at its default bandwidth)


class BacklashComp:
    def __init__(self, play: Vec3, band: Vec3, period: float) -> None:
        self.h = (0.5 * play[0], 0.5 * play[1], 0.5 * play[2])
        self.band = band
        self.played = tuple(j for j in (0, 1, 2) if play[j] > 0.0)  # the joints with play
        self.hold = max(1, round(PLAY_HOLD_S / period))
        self.reset()

    def reset(self) -> None:
        """A new start: no flank known yet, so in the play until each has held for PLAY_HOLD_S."""
        self.flank = [0.0, 0.0, 0.0]
        self.quiet = 0  # cycles since any joint with play changed flank

    def settled(self) -> bool:
        """Every joint with play on one flank for at least PLAY_HOLD_S (the payload may learn, 8q)."""
        return self.quiet >= self.hold

    def link(self, q: Vec3, t: Terms, cqd: Vec3, qdd_ref: Vec3) -> Vec3:
        """The link angles behind the rotors' q (eq. 8p); t and cqd: the model's terms and C0 qd at q. Called
        once a step: it counts the flank changes (``settled``)."""
        a1, a2, a3 = qdd_ref
        h, b = self.h, self.band
        tl1 = t.m11 * a1 + cqd[0]
        tl2 = t.m22 * a2 + t.m23 * a3 + cqd[1] + t.G2
        tl3 = t.m23 * a2 + t.m33 * a3 + cqd[2] + t.G3
        fl = self.flank
        changed = False
        for j in self.played:
            side = math.copysign(1.0, (tl1, tl2, tl3)[j])
            if side != fl[j]:
                fl[j] = side
                changed = True
        self.quiet = 0 if changed else self.quiet + 1
        return (
            q[0] - h[0] * _tanh(tl1 / b[0]),
            q[1] - h[1] * _tanh(tl2 / b[1]),
            q[2] - h[2] * _tanh(tl3 / b[2]),
        )
