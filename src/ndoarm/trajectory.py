"""Reference trajectories (pure). For now the paper's sinusoid (controller.md 2.2); waypoint files,
validation, pre-sampling and the quintic approach move come with the daemon."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ndoarm.control.controllers import RefSample
from ndoarm.model import Vec3


@dataclass(frozen=True, slots=True)
class Sinusoid:
    """q_d,i(t) = offset_i + amplitude_i sin(omega_i t + phase_i). The paper's reference is
    amplitude 1, omega 1, phase 0, offset 0 on every joint (INFERRED, controller.md 2.2)."""

    amplitude: Vec3 = (1.0, 1.0, 1.0)
    omega: Vec3 = (1.0, 1.0, 1.0)
    phase: Vec3 = (0.0, 0.0, 0.0)
    offset: Vec3 = (0.0, 0.0, 0.0)

    def at(self, t: float) -> RefSample:
        q = [0.0, 0.0, 0.0]
        qd = [0.0, 0.0, 0.0]
        qdd = [0.0, 0.0, 0.0]
        for i in range(3):
            a, w = self.amplitude[i], self.omega[i]
            x = w * t + self.phase[i]
            s, c = math.sin(x), math.cos(x)
            q[i] = self.offset[i] + a * s
            qd[i] = a * w * c
            qdd[i] = -a * w * w * s
        return RefSample((q[0], q[1], q[2]), (qd[0], qd[1], qd[2]), (qdd[0], qdd[1], qdd[2]))
