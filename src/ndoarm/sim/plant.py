"""The simulated arm's physics: true parameters (with payload and friction), external disturbances,
RK4 at >= 10 kHz with the joint torque held between commands. Pure."""

from __future__ import annotations

import math

from ndoarm.control.model import ArmParams, Vec3
from ndoarm.control.plant import rk4_hold
from ndoarm.sim.config import Disturbance


def disturbance_at(dist: tuple[Disturbance, ...], t: float) -> Vec3:
    d = [0.0, 0.0, 0.0]
    for x in dist:
        if x.kind == "step":
            if t >= x.time:
                d[x.joint] += x.torque
        elif x.kind == "sine":
            if t >= x.time:
                d[x.joint] += x.torque * math.sin(2.0 * math.pi * x.frequency_hz * (t - x.time) + x.phase)
        elif x.time <= t < x.time + x.duration:  # impulse
            d[x.joint] += x.torque
    return (d[0], d[1], d[2])


class SimPlant:
    def __init__(
        self, arm: ArmParams, q0: Vec3, disturbances: tuple[Disturbance, ...], rate_hz: float
    ) -> None:
        self.arm = arm
        self.x = (*q0, 0.0, 0.0, 0.0)
        self.t = 0.0
        self.disturbances = disturbances
        self.h = 1.0 / rate_hz
        self.last_disturbance: Vec3 = disturbance_at(disturbances, 0.0)

    @property
    def q(self) -> Vec3:
        return (self.x[0], self.x[1], self.x[2])

    @property
    def qd(self) -> Vec3:
        return (self.x[3], self.x[4], self.x[5])

    def advance(self, tau: Vec3, duration: float) -> None:
        """Integrate ``duration`` seconds with joint torque ``tau`` held (plus the disturbances, which are
        re-evaluated at every internal step)."""
        n = max(1, math.ceil(duration / self.h - 1e-9))
        h = duration / n
        for _ in range(n):
            d = disturbance_at(self.disturbances, self.t) if self.disturbances else (0.0, 0.0, 0.0)
            self.x = rk4_hold(self.arm, self.x, (tau[0] + d[0], tau[1] + d[1], tau[2] + d[2]), h, 1)
            self.t += h
        self.last_disturbance = (
            disturbance_at(self.disturbances, self.t) if self.disturbances else (0.0, 0.0, 0.0)
        )
