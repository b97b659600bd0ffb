"""Reference trajectories as values: the paper's sinusoid (controller.md 2.2), waypoints, and a reference
pre-sampled at the loop period. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ndoarm.control.controllers import RefSample
from ndoarm.control.model import Vec3
from ndoarm.errors import TrajectoryError  # noqa: F401  (re-exported by ndoarm.trajectory)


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


@dataclass(frozen=True, slots=True)
class Waypoints:
    t: np.ndarray  # (n,)
    q: np.ndarray  # (n, 3)
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None


@dataclass(frozen=True, slots=True)
class Sampled:
    """A reference pre-sampled at the loop period: q, qd, qdd of shape (n, 3). Past the end the last
    position is held at rest."""

    name: str
    period: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    @property
    def n(self) -> int:
        return int(self.q.shape[0])

    @property
    def duration(self) -> float:
        return (self.n - 1) * self.period

    def at(self, k: int) -> RefSample:
        if k >= self.n - 1:
            q = self.q[-1]
            return RefSample((float(q[0]), float(q[1]), float(q[2])), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        k = max(k, 0)
        q, qd, qdd = self.q[k], self.qd[k], self.qdd[k]
        return RefSample(
            (float(q[0]), float(q[1]), float(q[2])),
            (float(qd[0]), float(qd[1]), float(qd[2])),
            (float(qdd[0]), float(qdd[1]), float(qdd[2])),
        )


def sample_sinusoid(name: str, s: Sinusoid, duration: float, period: float) -> Sampled:
    ts = np.arange(0.0, duration + period / 2, period)[:, None]
    a, w, ph, off = (np.array(x)[None, :] for x in (s.amplitude, s.omega, s.phase, s.offset))
    x = w * ts + ph
    return Sampled(name, period, off + a * np.sin(x), a * w * np.cos(x), -a * w * w * np.sin(x))
