"""Interpolation of waypoints (scipy splines) and pre-sampling at the loop period. Pure."""

from __future__ import annotations

import numpy as np

from ndoarm.trajectory.sources import Sampled, Waypoints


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
