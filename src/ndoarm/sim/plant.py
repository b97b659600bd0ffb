"""The simulated arm's physics: true parameters (with payload and stick-slip friction, docs/controller.md
eq. 2.3a), external disturbances, the plant of control/plant.py stepped at ``plant_rate_hz`` with the
joint torque held between commands, and at STIFF_RATE_HZ near a mechanical stop. Pure."""

from __future__ import annotations

import math

from ndoarm.control import compliant
from ndoarm.control.model import ArmParams, Vec3, consts
from ndoarm.control.plant import Extra, rk4_hold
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
# CHOSEN: the stops' spring (sqrt(1e5 / 5e-3) = 4.5e3 rad/s on the platform) needs RK4 steps of 0.1 ms
# (h w = 0.45, its stability bound is 2.8); the free arm does not, so only an interval that may touch a
# stop is stepped this fine
STIFF_RATE_HZ = 10_000.0
# CHOSEN: an interval may touch a stop when a joint is within this of one, plus the distance its velocity
# covers: more than the 1.8 mrad a platform joint travels from rest in 1 ms at its motor's peak torque
STOP_MARGIN = 0.02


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
        self.k = consts(arm)
        self.stops = hard_stops
        self.extra = None if hard_stops is None else (lambda q, qd: stop_torque(hard_stops, q, qd))
        # eq. 2.3d: a compliant arm's state has its rotors' too, and the motors measure the rotors
        self.gear = compliant.gear(arm) if compliant.compliant(arm) else None
        self.x: tuple[float, ...] = (*q0, 0.0, 0.0, 0.0) if self.gear is None else compliant.initial(q0)
        self._m = 0 if self.gear is None else 6  # where the motors' (q, qd) start in x
        self.t = 0.0
        self.disturbances = disturbances
        self.h = 1.0 / rate_hz
        self.h_stiff = min(self.h, 1.0 / STIFF_RATE_HZ)
        self.last_disturbance: Vec3 = disturbance_at(disturbances, 0.0)

    @property
    def q(self) -> Vec3:
        """The joint angles as the motors' encoders measure them (a compliant joint's rotor, 2.3d)."""
        m = self._m
        return (self.x[m], self.x[m + 1], self.x[m + 2])

    @property
    def qd(self) -> Vec3:
        m = self._m + 3
        return (self.x[m], self.x[m + 1], self.x[m + 2])

    @property
    def link_q(self) -> Vec3:
        """The links' true angles (the ground truth; q itself on a rigid arm)."""
        return (self.x[0], self.x[1], self.x[2])

    @property
    def link_qd(self) -> Vec3:
        return (self.x[3], self.x[4], self.x[5])

    def near_stop(self, duration: float) -> bool:
        """Whether a joint may touch its stop within ``duration`` (STOP_MARGIN)."""
        stops = self.stops
        if stops is None:
            return False
        x = self.x
        for i in (0, 1, 2):
            lo, hi = stops[i]
            reach = STOP_MARGIN + abs(x[3 + i]) * duration
            if x[i] > hi - reach or x[i] < lo + reach:
                return True
        return False

    def advance(self, tau: Vec3, duration: float, stiff: bool = False) -> None:
        """Integrate ``duration`` seconds with joint torque ``tau`` held (plus the disturbances, which are
        re-evaluated at every internal step). ``stiff``: the caller's torque is itself stiff (a motor's
        PD law): steps no longer than STIFF_RATE_HZ's, as near a stop."""
        fine = stiff or self.near_stop(duration)
        n = max(1, math.ceil(duration / (self.h_stiff if fine else self.h) - 1e-9))
        h = duration / n
        extra = self.extra if fine else None
        if self.gear is not None:
            self._advance_compliant(tau, n, h, extra)
            return
        if not self.disturbances:
            self.x = rk4_hold(self.arm, self.x, tau, h, n, extra, k=self.k)
            self.t += duration
            return
        for _ in range(n):
            d = disturbance_at(self.disturbances, self.t)
            tau_d = (tau[0] + d[0], tau[1] + d[1], tau[2] + d[2])
            self.x = rk4_hold(self.arm, self.x, tau_d, h, 1, extra, k=self.k)
            self.t += h
        self.last_disturbance = disturbance_at(self.disturbances, self.t)

    def _advance_compliant(self, tau: Vec3, n: int, h: float, extra: Extra | None) -> None:
        """The motors' torque on the rotors; the disturbances and the stops on the links (eq. 2.3d)."""
        g = self.gear
        assert g is not None
        k = STOP_STIFFNESS if extra is not None else 0.0
        for _ in range(n):
            d = disturbance_at(self.disturbances, self.t)

            def on_links(q: Vec3, qd: Vec3, d: Vec3 = d) -> Vec3:
                e = extra(q, qd) if extra is not None else (0.0, 0.0, 0.0)
                return (e[0] + d[0], e[1] + d[1], e[2] + d[2])

            self.x = compliant.hold(g, self.x, tau, h, 1, on_links, k)  # type: ignore[arg-type]
            self.t += h
        self.last_disturbance = disturbance_at(self.disturbances, self.t)
