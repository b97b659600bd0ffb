"""Streaming setpoints (a planner or a teleoperation of the user's own): the ``streaming:`` section, the
check every setpoint passes before it reaches the loop, and the reference the loop follows (pure: cycle
numbers come in, samples go out).

A setpoint (q, optional qd, qdd) may come at any rate up to the loop's. Each is checked against the
position and velocity limits and against a per-step bound from the previous accepted one (the first:
from the held pose); a refused setpoint changes nothing (the motion goes on to the previous one). The
reference moves from where it is to each new setpoint over the
measured setpoint interval, filtered (``Stream``: continuous velocity, bounded acceleration, no lunge),
one interval behind. Past a setpoint the target goes on at its velocity; once no setpoint has come for
``holdover_s`` the loop stops the reference smoothly to rest (the smooth stop of daemon/motion.py) and
holds: never a stale target held with a velocity step; the drift past the last setpoint is about
|qd| (holdover_s + stop_time_s / 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any

from ndoarm.config import Key, load
from ndoarm.control.controllers import RefSample
from ndoarm.control.model import Vec3

ZERO3: Vec3 = (0.0, 0.0, 0.0)
INTERVAL_WEIGHT = 0.2  # exponential smoothing of the setpoint interval (CHOSEN)


@dataclass(frozen=True, slots=True)
class StreamingConfig:
    holdover_s: Annotated[
        float,
        Key("no setpoint this long -> smooth stop to rest (CHOSEN: 10 periods at 100 Hz)", "s", 0.002, 2.0),
    ] = 0.1
    max_step: Annotated[
        float,
        Key(
            "the step between consecutive setpoints, per joint (CHOSEN: 5 rad/s at 100 Hz)",
            "rad",
            0.0,
            0.5,
            lo_open=True,
        ),
    ] = 0.05
    max_interval_s: Annotated[
        float, Key("a setpoint interval longer than this is taken as this (CHOSEN)", "s", 0.001, 1.0)
    ] = 0.1
    bandwidth: Annotated[
        float,
        Key(
            "the reference filter's bandwidth (CHOSEN: settles in ~0.1 s, well below the loop)",
            "rad/s",
            1.0,
            300.0,
        ),
    ] = 60.0
    max_accel: Annotated[
        float,
        Key(
            "the bound on the reference's acceleration (CHOSEN: the trajectories' default limit)",
            "rad/s^2",
            0.1,
            1000.0,
        ),
    ] = 50.0
    stop_time_s: Annotated[
        float,
        Key("the stop to rest after a holdover or stream_end (CHOSEN: drift ~ qd * 0.1 s)", "s", 0.01, 5.0),
    ] = 0.2


def parse_streaming(d: Any, path: str = "streaming") -> StreamingConfig:
    return load(StreamingConfig, d, path)


def check_setpoint(
    sp: dict[str, Any],
    prev_q: Vec3,
    limits: tuple[tuple[float, float], ...],
    velocity_limit: Vec3,
    max_step: float,
) -> tuple[Vec3, Vec3 | None, Vec3 | None]:
    """(q, qd, qdd) of a valid setpoint; ValueError naming the joint and the bound otherwise."""

    def vec(key: str) -> Vec3 | None:
        v = sp.get(key)
        if v is None:
            return None
        if not isinstance(v, list | tuple) or len(v) != 3:
            raise ValueError(f"{key}: expected 3 numbers, got {v!r:.60}")
        out = []
        for i, x in enumerate(v):
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise ValueError(f"{key}[{i}]: expected a finite number, got {x!r}")
            out.append(float(x))
        return (out[0], out[1], out[2])

    q, qd, qdd = vec("q"), vec("qd"), vec("qdd")
    if q is None:
        raise ValueError("q: missing (3 joint angles, rad)")
    for i in range(3):
        lo, hi = limits[i]
        if not lo <= q[i] <= hi:
            raise ValueError(f"joint {i} setpoint {q[i]:+.4f} rad outside its limits [{lo:g}, {hi:g}]")
        if qd is not None and abs(qd[i]) > velocity_limit[i]:
            raise ValueError(f"joint {i} setpoint velocity {qd[i]:+.3f} rad/s beyond {velocity_limit[i]:g}")
        step = q[i] - prev_q[i]
        if abs(step) > max_step:
            raise ValueError(
                f"joint {i} setpoint {q[i]:+.4f} rad is {step:+.4f} rad from the previous one"
                f" (streaming.max_step {max_step:g} rad)"
            )
    return q, qd, qdd


class Stream:
    """The STREAMING reference, from ``start`` (the held pose, at rest).

    Each setpoint starts a target segment from where the target is to the setpoint over the (smoothed)
    setpoint interval, continued past it at the setpoint's velocity (given, or the segment's slope). The
    reference follows the target through a critically damped second-order filter with velocity
    feed-forward (bandwidth ``bandwidth``, acceleration within ``max_accel``): continuous velocity and
    bounded acceleration whatever the setpoints' timing (no lunge), one interval behind them on a ramp.
    """

    def __init__(
        self, cfg: StreamingConfig, period: float, start: Vec3, k: int, jerk: Vec3 = (5000.0,) * 3
    ) -> None:
        self.cfg = cfg
        self.T = period
        self.jerk = jerk  # rad/s^3: the filter's acceleration changes within the governor's jerk limit
        self.ref = RefSample(start, ZERO3, ZERO3)
        self.q, self.v, self.a = list(start), [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]  # the filter's state
        # the target holds the start pose, at rest, until the first setpoint (nothing moves without one)
        self.seg: tuple[int, list[float], list[float], list[float], float] = (
            k,
            list(start),
            list(start),
            [0.0] * 3,
            1.0,
        )
        self.last_k = k  # the cycle of the last setpoint (stream_begin counts as one)
        self.last_q = start
        self.interval = cfg.max_interval_s
        self.received = 0
        self.superseded = 0  # setpoints replaced by a newer one before a cycle took them

    def _target(self, k: int) -> tuple[list[float], list[float]]:
        k0, a, b, vel, h = self.seg
        s = (k - k0) * self.T
        if s <= h:
            return [a[i] + (b[i] - a[i]) * s / h for i in range(3)], [(b[i] - a[i]) / h for i in range(3)]
        return [b[i] + vel[i] * (s - h) for i in range(3)], list(vel)

    def on_setpoint(self, k: int, q: Vec3, qd: Vec3 | None, qdd: Vec3 | None) -> None:
        """A checked setpoint taken in cycle k: the target heads for it from where it is, continued at
        ``qd`` (given) past it. ``qdd`` is checked but not followed: the filter makes the reference's
        acceleration, within max_accel."""
        dt = max(k - self.last_k, 1) * self.T
        x = min(dt, self.cfg.max_interval_s)
        # the segment's length: the setpoints' interval, smoothed (a late or early one must not make the
        # reference sprint to it)
        self.interval = x if not self.received else self.interval + INTERVAL_WEIGHT * (x - self.interval)
        h = max(self.interval, self.T)
        now, _ = self._target(k)
        vel = list(qd) if qd is not None else [(q[i] - now[i]) / h for i in range(3)]
        self.seg = (k, now, list(q), vel, h)
        self.last_k, self.last_q = k, q
        self.received += 1

    def expired(self, k: int) -> bool:
        """No setpoint for holdover_s since the last one (before the first one the pose is held)."""
        return self.received > 0 and (k - self.last_k) * self.T > self.cfg.holdover_s

    def reference(self, k: int) -> RefSample:
        x, xv = self._target(k)
        w, amax, T = self.cfg.bandwidth, self.cfg.max_accel, self.T
        q, v, acc = self.q, self.v, self.a
        for i in range(3):
            a = w * w * (x[i] - q[i]) + 2.0 * w * (xv[i] - v[i])
            da = self.jerk[i] * T
            a = max(acc[i] - da, min(acc[i] + da, max(-amax, min(amax, a))))
            # integrated as the governor checks it: acceleration linear over the period
            q[i] += v[i] * T + (2.0 * acc[i] + a) * T * T / 6.0
            v[i] += (acc[i] + a) * T / 2.0
            acc[i] = a
        self.ref = RefSample((q[0], q[1], q[2]), (v[0], v[1], v[2]), (acc[0], acc[1], acc[2]))
        return self.ref
