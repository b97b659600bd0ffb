"""Interpolation of waypoints (scipy splines) and pre-sampling at the loop period. Pure."""

from __future__ import annotations

import numpy as np

from ndoarm.trajectory.sources import Sampled, Waypoints

DENSE_SPACING_S = 0.02  # CHOSEN: waypoints closer than this (median) are samples of a path, not poses
KNOT_SPACING_S = 0.02  # CHOSEN: a dense file is fitted with cubic B-spline knots this far apart


def _dense_fit(t: np.ndarray, q: np.ndarray):
    """A least-squares cubic spline with knots every KNOT_SPACING_S: it follows the data to their
    rounding but does not differentiate the rounding (a 1 kHz file with 4 decimals gave qdd noise of
    ~400 rad/s^2 interpolated), and it imposes no rest at the ends (clamped ends on 1 ms spacing
    invented ~2000 rad/s^2): the approach and the appended stop take the file's own velocity."""
    from scipy.interpolate import make_lsq_spline

    n = max(1, round(float(t[-1]) / KNOT_SPACING_S))
    interior = np.linspace(0.0, float(t[-1]), n + 1)[1:-1]
    knots = np.concatenate([[0.0] * 4, interior, [float(t[-1])] * 4])
    return make_lsq_spline(t, q, knots, k=3, axis=0)


def spline(wp: Waypoints):
    """A C2 interpolant of the waypoints (scipy): quintic Hermite through q, qd, qdd when all are given,
    cubic Hermite with q, qd; with q alone, for poses, a quintic Hermite through the clamped cubic
    spline's velocities and accelerations at the poses but at rest with zero acceleration at both ends
    (the clamped cubic alone starts with an acceleration step: 33 rad/s^2 for docs/client.md's `wave`,
    which no approach from rest can meet without swinging), or for a dense
    file (median spacing < DENSE_SPACING_S) a least-squares fit (``_dense_fit``). Returns
    f(t) -> (q, qd, qdd)."""
    from scipy.interpolate import BPoly, CubicHermiteSpline, CubicSpline

    t = wp.t - wp.t[0]
    if wp.qdd is not None and wp.qd is not None:
        pp = BPoly.from_derivatives(t, np.stack([wp.q, wp.qd, wp.qdd], axis=1))
    elif wp.qd is not None:
        pp = CubicHermiteSpline(t, wp.q, wp.qd, axis=0)
    elif len(t) > 8 and float(np.median(np.diff(t))) < DENSE_SPACING_S:
        pp = _dense_fit(t, wp.q)
    else:
        # the clamped cubic's velocities and accelerations at the poses, but zero acceleration at the
        # two ends: a quintic Hermite through them (C2, as local as the cubic: no ringing)
        cs = CubicSpline(t, wp.q, axis=0, bc_type="clamped")
        qd, qdd = cs(t, 1), cs(t, 2)
        qdd[0] = qdd[-1] = 0.0
        pp = BPoly.from_derivatives(t, np.stack([wp.q, qd, qdd], axis=1))
    d1, d2 = pp.derivative(1), pp.derivative(2)

    def f(ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return pp(ts), d1(ts), d2(ts)

    return f, float(t[-1])


def sample_waypoints(name: str, wp: Waypoints, period: float) -> Sampled:
    f, dur = spline(wp)
    ts = np.arange(0.0, dur + period / 2, period)
    q, qd, qdd = f(ts)
    return Sampled(name, period, q, qd, qdd)
