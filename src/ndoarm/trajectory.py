"""Reference trajectories: the paper's sinusoid (controller.md 2.2), CSV / YAML waypoint files
interpolated with scipy splines, validation against the limits, pre-sampling at the loop period (off the
RT thread), and the quintic approach move from the current position to a trajectory's first point."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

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


# --- waypoint files, validation, pre-sampling, approach moves ------------------------------------------


class TrajectoryError(ValueError):
    """A trajectory that must not be run; the message names the row / time and joint."""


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


def _read_csv(path: Path) -> Waypoints:
    import csv

    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise TrajectoryError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    need = ["t", "q1", "q2", "q3"]
    if header[:4] != need:
        raise TrajectoryError(f"{path}: header must start with t,q1,q2,q3, got {','.join(header)}")
    allowed = [*need, "qd1", "qd2", "qd3", "qdd1", "qdd2", "qdd3"]
    if header not in (allowed[:4], allowed[:7], allowed):
        raise TrajectoryError(
            f"{path}: columns must be t,q1..q3 [,qd1..qd3 [,qdd1..qdd3]], got {','.join(header)}"
        )
    data = []
    for i, row in enumerate(rows[1:], start=1):
        if len(row) != len(header):
            raise TrajectoryError(f"{path}: row {i}: {len(row)} values, expected {len(header)}")
        try:
            data.append([float(x) for x in row])
        except ValueError:
            raise TrajectoryError(f"{path}: row {i}: not a number in {row}") from None
    a = np.array(data, dtype=float).reshape(-1, len(header))
    return Waypoints(
        a[:, 0],
        a[:, 1:4],
        a[:, 4:7] if len(header) >= 7 else None,
        a[:, 7:10] if len(header) == 10 else None,
    )


def _read_yaml(path: Path) -> Waypoints:
    import yaml

    try:
        d = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise TrajectoryError(f"{path}: not valid YAML: {exc}") from None
    pts = d.get("points") if isinstance(d, dict) else None
    if not isinstance(pts, list) or not pts:
        raise TrajectoryError(f"{path}: expected a mapping with a non-empty list 'points'")
    t, q, qd, qdd = [], [], [], []
    for i, p in enumerate(pts):
        if not isinstance(p, dict) or "t" not in p or "q" not in p:
            raise TrajectoryError(f"{path}: points[{i}]: expected {{t: ..., q: [3 numbers]}}")
        try:
            t.append(float(p["t"]))
            vals = [np.asarray(p[k], dtype=float) if k in p else None for k in ("q", "qd", "qdd")]
        except (TypeError, ValueError):
            raise TrajectoryError(f"{path}: points[{i}]: not a number") from None
        for k, v in zip(("q", "qd", "qdd"), vals, strict=True):
            if v is not None and v.shape != (3,):
                raise TrajectoryError(f"{path}: points[{i}].{k}: expected 3 numbers")
        q.append(vals[0])
        qd.append(vals[1])
        qdd.append(vals[2])

    def stack(xs: list, key: str) -> np.ndarray | None:
        if all(x is None for x in xs):
            return None
        if any(x is None for x in xs):
            raise TrajectoryError(f"{path}: '{key}' given for some points only")
        return np.array(xs)

    return Waypoints(np.array(t), np.array(q), stack(qd, "qd"), stack(qdd, "qdd"))


def load_waypoints(path: str | Path) -> Waypoints:
    p = Path(path)
    if not p.exists():
        raise TrajectoryError(f"{p}: no such file")
    wp = _read_yaml(p) if p.suffix in (".yaml", ".yml") else _read_csv(p)
    check_waypoints(wp, str(p))
    return wp


def check_waypoints(wp: Waypoints, where: str = "trajectory") -> None:
    n = len(wp.t)
    if n < 2:
        raise TrajectoryError(f"{where}: needs at least 2 points, got {n}")
    for name, arr in (("t", wp.t[:, None]), ("q", wp.q), ("qd", wp.qd), ("qdd", wp.qdd)):
        if arr is None:
            continue
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            row, j = bad[0]
            what = "time" if name == "t" else f"{name} joint {j + 1}"
            raise TrajectoryError(f"{where}: row {row + 1}: {what} is not finite ({arr[row, j]})")
    dt = np.diff(wp.t)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0)) + 1
        raise TrajectoryError(
            f"{where}: row {i + 1}: time {wp.t[i]:g} is not after row {i}'s {wp.t[i - 1]:g}"
        )


def spline(wp: Waypoints):
    """A C2 interpolant of the waypoints (scipy): quintic Hermite through q, qd, qdd when all are given,
    cubic Hermite with q, qd, else a cubic spline at rest at both ends. Returns f(t) -> (q, qd, qdd)."""
    from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

    t = wp.t - wp.t[0]
    if wp.qdd is not None and wp.qd is not None:
        pp = BPoly.from_derivatives(t, np.stack([wp.q, wp.qd, wp.qdd], axis=1))
    elif wp.qd is not None:
        pp = CubicHermiteSpline(t, wp.q, wp.qd, axis=0)
    else:
        pp = CubicSpline(t, wp.q, axis=0, bc_type="clamped")
    d1, d2 = pp.derivative(1), pp.derivative(2)

    def f(ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return pp(ts), d1(ts), d2(ts)

    return f, float(t[-1])


def sample_waypoints(name: str, wp: Waypoints, period: float) -> Sampled:
    f, dur = spline(wp)
    ts = np.arange(0.0, dur + period / 2, period)
    q, qd, qdd = f(ts)
    return Sampled(name, period, q, qd, qdd)


def sample_sinusoid(name: str, s: Sinusoid, duration: float, period: float) -> Sampled:
    ts = np.arange(0.0, duration + period / 2, period)[:, None]
    a, w, ph, off = (np.array(x)[None, :] for x in (s.amplitude, s.omega, s.phase, s.offset))
    x = w * ts + ph
    return Sampled(name, period, off + a * np.sin(x), a * w * np.cos(x), -a * w * w * np.sin(x))


def validate(tr: Sampled, safety: Any, nominal: Any) -> None:
    """Limits on the pre-sampled reference: positions, velocities, accelerations, and the torque the
    nominal model needs (M0 qdd + C0 qd + G0 within ``torque_margin`` of the torque limit)."""
    from ndoarm.model import consts, coriolis_times, mass_times, terms

    for name, arr in (("position", tr.q), ("velocity", tr.qd), ("acceleration", tr.qdd)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            k, j = bad[0]
            raise TrajectoryError(f"{tr.name}: t={k * tr.period:.3f} s joint {j + 1}: {name} is not finite")
    for j in range(3):
        lo, hi = safety.position_limits[j]
        out = np.nonzero((tr.q[:, j] < lo) | (tr.q[:, j] > hi))[0]
        if out.size:
            k = out[0]
            raise TrajectoryError(
                f"{tr.name}: t={k * tr.period:.3f} s joint {j + 1}: position {tr.q[k, j]:.4f} rad"
                f" outside [{lo:g}, {hi:g}]"
            )
        for name, arr, lim in (
            ("velocity", tr.qd, safety.velocity_limit[j]),
            ("acceleration", tr.qdd, safety.acceleration_limit[j]),
        ):
            out = np.nonzero(np.abs(arr[:, j]) > lim)[0]
            if out.size:
                k = out[0]
                raise TrajectoryError(
                    f"{tr.name}: t={k * tr.period:.3f} s joint {j + 1}: {name} {arr[k, j]:.4g}"
                    f" over the limit {lim:g}"
                )
    kc = consts(nominal)
    lim = [safety.torque_margin * x for x in safety.torque_limit]
    for k in range(0, tr.n, 1):
        q, qd, qdd = tr.q[k], tr.qd[k], tr.qdd[k]
        t = terms(kc, float(q[1]), float(q[2]))
        m = mass_times(t, (float(qdd[0]), float(qdd[1]), float(qdd[2])))
        v = (float(qd[0]), float(qd[1]), float(qd[2]))
        c = coriolis_times(t, v, v)
        tau = (m[0] + c[0], m[1] + c[1] + t.G2, m[2] + c[2] + t.G3)
        for j in range(3):
            if abs(tau[j]) > lim[j]:
                raise TrajectoryError(
                    f"{tr.name}: t={k * tr.period:.3f} s joint {j + 1}: needs {tau[j]:.3f} N m, more than "
                    f"{safety.torque_margin:.0%} of the {safety.torque_limit[j]:g} N m limit"
                    " (too fast or too far)"
                )


def quintic(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, T: float) -> tuple[float, ...]:
    """Coefficients c0..c5 of the quintic through (p, v, a) at 0 and T."""
    T2, T3, T4, T5 = T * T, T**3, T**4, T**5
    c0, c1, c2 = p0, v0, a0 / 2.0
    h = p1 - (c0 + c1 * T + c2 * T2)
    dv = v1 - (c1 + 2 * c2 * T)
    da = a1 - 2 * c2
    c3 = (10 * h - 4 * dv * T + 0.5 * da * T2) / T3
    c4 = (-15 * h + 7 * dv * T - da * T2) / T4
    c5 = (6 * h - 3 * dv * T + 0.5 * da * T2) / T5
    return (c0, c1, c2, c3, c4, c5)


def eval_quintic(c: tuple[float, ...], t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c0, c1, c2, c3, c4, c5 = c
    q = c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5))))
    qd = c1 + t * (2 * c2 + t * (3 * c3 + t * (4 * c4 + t * 5 * c5)))
    qdd = 2 * c2 + t * (6 * c3 + t * (12 * c4 + t * 20 * c5))
    return q, qd, qdd


def with_approach(tr: Sampled, q_start: Vec3, safety: Any, min_time: float = 0.5) -> tuple[Sampled, int]:
    """Prepend a quintic move from rest at q_start to the trajectory's first (q, qd, qdd). Its duration
    is the shortest (in 0.1 s steps from ``min_time``) whose peak speed stays within ``approach_speed``
    and whose acceleration stays within the acceleration limits. Returns (plan, approach samples)."""
    P = tr.period
    first = tr.at(0)
    dist = max(abs(first.q[j] - q_start[j]) for j in range(3))
    T = max(min_time, 1.875 * dist / safety.approach_speed)
    for _ in range(200):
        n = round(T / P)
        ts = np.arange(n) * P
        parts = [
            eval_quintic(quintic(q_start[j], 0.0, 0.0, first.q[j], first.qd[j], first.qdd[j], n * P), ts)
            for j in range(3)
        ]
        q = np.stack([p[0] for p in parts], axis=1)
        qd = np.stack([p[1] for p in parts], axis=1)
        qdd = np.stack([p[2] for p in parts], axis=1)
        speed_ok = all(
            np.abs(qd[:, j]).max() <= max(safety.approach_speed, abs(first.qd[j])) for j in range(3)
        )
        acc_ok = all(np.abs(qdd[:, j]).max() <= safety.acceleration_limit[j] for j in range(3))
        if speed_ok and acc_ok:
            break
        T += 0.1
    plan = Sampled(
        tr.name,
        P,
        np.concatenate([q, tr.q]),
        np.concatenate([qd, tr.qd]),
        np.concatenate([qdd, tr.qdd]),
    )
    return plan, n
