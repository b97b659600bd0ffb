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
        if x.kind in ("step", "contact"):  # "contact": injected at run time (sim/inject.py)
            if t >= x.time:
                d[x.joint] += x.torque
        elif x.kind == "sine":
            if t >= x.time:
                d[x.joint] += x.torque * math.sin(2.0 * math.pi * x.frequency_hz * (t - x.time) + x.phase)
        elif x.time <= t < x.time + x.duration:  # impulse
            d[x.joint] += x.torque
    return (d[0], d[1], d[2])


# the mechanical stops: a stiff damped spring beyond each (CHOSEN: 1e5 N m/rad compresses < 3e-5 rad under
# the homing torques, far below one position LSB; 30 N m s/rad damps it at ~0.5 of critical on the
# platform's reflected inertia; both stable under RK4 at 10 kHz)
STOP_STIFFNESS = 1.0e5
STOP_DAMPING = 30.0


def stop_torque(stops: tuple[tuple[float, float], ...], q: Vec3, qd: Vec3) -> Vec3:
    out = [0.0, 0.0, 0.0]
    for i in (0, 1, 2):
        lo, hi = stops[i]
        if q[i] > hi:
            out[i] = -STOP_STIFFNESS * (q[i] - hi) - STOP_DAMPING * max(qd[i], 0.0)
        elif q[i] < lo:
            out[i] = STOP_STIFFNESS * (lo - q[i]) - STOP_DAMPING * min(qd[i], 0.0)
    return (out[0], out[1], out[2])


class SimPlant:
    def __init__(
        self,
        arm: ArmParams,
        q0: Vec3,
        disturbances: tuple[Disturbance, ...],
        rate_hz: float,
        hard_stops: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None = None,
    ) -> None:
        self.arm = arm
        self.stops = hard_stops
        self.extra = None if hard_stops is None else (lambda q, qd: stop_torque(hard_stops, q, qd))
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
            tau_d = (tau[0] + d[0], tau[1] + d[1], tau[2] + d[2])
            self.x = rk4_hold(self.arm, self.x, tau_d, h, 1, self.extra)
            self.t += h
        self.last_disturbance = (
            disturbance_at(self.disturbances, self.t) if self.disturbances else (0.0, 0.0, 0.0)
        )
