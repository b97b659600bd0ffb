"""Joint friction identification from constant-velocity sweeps (docs/controller.md 5.6). Pure.

For a joint j at speed v the sweep moves j alone (the others held) from ``lo`` to ``hi`` at +v, rests,
and comes back at -v over the same positions. With only j moving, j's row of C0(q, qd) qd is zero and at
constant velocity M0 qdd = 0, so the torque the controller sends there is tau_j = G_j(q) + F_j(v) +
(model error at q). Over the same positions the +v and -v passes see the same gravity and model error:

  h(v) = (mean(tau_j - G0_j(q)) over +v  -  mean(tau_j - G0_j(q)) over -v) / 2 = F_c + F_v v

and a least-squares line through h(v_i) over the speeds gives F_c (intercept) and F_v (slope), the
coefficients of eq. 8i.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ndoarm.control.model import ArmParams, consts, terms

RAMP_ACCEL = 2.0  # rad/s^2, CHOSEN: the peak acceleration of the cosine ramps
MIN_RAMP_S = 0.2  # CHOSEN
SETTLE_S = 0.15  # CHOSEN: left out after each ramp before the torque is averaged
REST_S = 0.3  # CHOSEN: at rest between the two passes
SAMPLE_S = 0.005  # waypoint spacing sent to the daemon (it interpolates q, qd, qdd)


@dataclass(frozen=True, slots=True)
class Sweep:
    joint: int
    speed: float
    t: np.ndarray  # (n,)
    q: np.ndarray  # (n, 3)
    qd: np.ndarray
    qdd: np.ndarray
    windows: tuple[tuple[float, float, float], ...]  # (t0, t1, signed speed): the cruises, plan time


def _ramp(v0: float, v1: float, T: float, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity from v0 to v1 over T with a cosine blend: (distance, velocity, acceleration) at ts."""
    dv = v1 - v0
    w = math.pi / T
    v = v0 + dv * (1.0 - np.cos(w * ts)) / 2.0
    a = dv * w * np.sin(w * ts) / 2.0
    x = v0 * ts + dv * (ts - np.sin(w * ts) / w) / 2.0
    return x, v, a


def sweep(joint: int, speed: float, hold: tuple[float, float, float], lo: float, hi: float) -> Sweep:
    """The waypoints of one sweep of ``joint`` at ``speed`` over [lo, hi] (the others at ``hold``),
    starting and ending at rest at lo; raises ValueError when the band is too short for the speed."""
    if not speed > 0.0 or not hi > lo:
        raise ValueError(f"need speed > 0 and hi > lo, got speed {speed:g}, band [{lo:g}, {hi:g}]")
    Tr = max(MIN_RAMP_S, speed * math.pi / (2.0 * RAMP_ACCEL))
    d_ramp = speed * Tr / 2.0
    cruise = (hi - lo - 2.0 * d_ramp) / speed
    if cruise < 2.0 * SETTLE_S:
        raise ValueError(
            f"joint {joint}: a band of {hi - lo:.3g} rad is too short for {speed:g} rad/s "
            f"(needs {2 * d_ramp + 2 * SETTLE_S * speed:.3g} rad)"
        )
    # (duration, v0, v1): a ramp unless v0 == v1; at rest first, so that the first pass, like the
    # second, starts from a joint at rest (the approach to lo may end still moving)
    segs: list[tuple[float, float, float]] = [(REST_S, 0.0, 0.0)]
    windows = []
    t0 = REST_S
    for sgn in (1.0, -1.0):
        v = sgn * speed
        segs += [(Tr, 0.0, v), (cruise, v, v), (Tr, v, 0.0), (REST_S, 0.0, 0.0)]
        windows.append((t0 + Tr, t0 + Tr + cruise, v))
        t0 += 2.0 * Tr + cruise + REST_S
    ts_all, x_all, v_all, a_all = [], [], [], []
    t, x = 0.0, lo
    for dur, v0, v1 in segs:
        ts = np.arange(0.0, dur, SAMPLE_S)
        if v0 == v1:
            xs, vs, acc = v0 * ts, np.full_like(ts, v0), np.zeros_like(ts)
        else:
            xs, vs, acc = _ramp(v0, v1, dur, ts)
        ts_all.append(t + ts)
        x_all.append(x + xs)
        v_all.append(vs)
        a_all.append(acc)
        x += v0 * dur + (v1 - v0) * dur / 2.0
        t += dur
    ts_all.append(np.array([t]))
    x_all.append(np.array([lo]))  # back where it started, at rest
    v_all.append(np.zeros(1))
    a_all.append(np.zeros(1))
    tt = np.concatenate(ts_all)
    q = np.tile(np.asarray(hold, float), (tt.size, 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    q[:, joint] = np.concatenate(x_all)
    qd[:, joint] = np.concatenate(v_all)
    qdd[:, joint] = np.concatenate(a_all)
    return Sweep(joint, speed, tt, q, qd, qdd, tuple(windows))


def cruise_torque(
    t: np.ndarray,
    q: np.ndarray,
    qd_ref: np.ndarray,
    tau: np.ndarray,
    joint: int,
    v: float,
    nominal: ArmParams,
) -> float:
    """mean(tau_j - G0_j(q)) over the telemetry rows of the cruise at reference velocity v (the longest
    run of rows with qd_ref_j = v), SETTLE_S left out at both ends so both passes cover the same
    positions."""
    m = cruise_rows(t, qd_ref, joint, v, SETTLE_S)
    if np.count_nonzero(m) < 10:
        raise ValueError(f"joint {joint}: only {np.count_nonzero(m)} rows at {v:g} rad/s after settling")
    return float(gravity_less(tau[m], q[m], joint, nominal).mean())


def gravity_less(tau: np.ndarray, q: np.ndarray, joint: int, nominal: ArmParams) -> np.ndarray:
    """tau_j - G0_j(q) per row."""
    if joint == 0:
        return tau[:, 0].astype(float)
    k = consts(nominal)
    g = np.array([terms(k, x[1], x[2])[7 if joint == 1 else 8] for x in q])
    return tau[:, joint] - g


def cruise_rows(t: np.ndarray, qd_ref: np.ndarray, joint: int, v: float, settle: float) -> np.ndarray:
    """The rows of the cruise at reference velocity v (its longest run), ``settle`` left out at both ends."""
    on = np.abs(qd_ref[:, joint] - v) <= 1e-6 * max(1.0, abs(v))
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    if edges.size == 0:
        raise ValueError(f"joint {joint}: no telemetry at the cruise speed {v:g} rad/s")
    runs = list(zip(edges[::2], edges[1::2], strict=True))
    a, b = max(runs, key=lambda r: r[1] - r[0])
    m = np.zeros(t.size, bool)
    m[a:b] = True
    return m & (t >= t[a] + settle) & (t <= t[b - 1] - settle)


def fit(speeds: list[float], h: list[float]) -> tuple[float, float, float]:
    """Least squares h = F_c + F_v v: (F_c, F_v, rms residual). One speed gives F_v = 0."""
    v = np.asarray(speeds, float)
    y = np.asarray(h, float)
    if v.size == 1:
        return float(y[0]), 0.0, 0.0
    A = np.stack([np.ones_like(v), v], axis=1)
    (fc, fv), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ np.array([fc, fv])
    return float(fc), float(fv), float(np.sqrt((res**2).mean()))
