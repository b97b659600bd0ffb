"""The motors' torque ripple from the constant-velocity sweeps of identify/friction.py (docs/controller.md
5.6, issue 26). Pure.

Ripple. Over a cruise only joint j moves, at constant velocity, so the torque the loop sends is
tau_j = G_j(q) + F_j(v) - r_j(q_j) + (model error): the loop pushes against the ripple r_j the motor
adds (2.3c). Over both passes of every speed, a least-squares fit of

  tau_j - G0_j(q) = c + d sgn(v) + s sin(n_j q_j) + k cos(n_j q_j)

gives the ripple r_hat_j = -s sin(n_j q_j) - k cos(n_j q_j): the start of the on-line feed-forward
(8m). The speeds must keep the ripple's frequency n_j v / 2 pi well inside the loop's bandwidth (a
fraction of a hertz to a few hertz), or the loop does not follow it.

The friction's static part is not identified here: from a ramp out of rest the joint creeps out of
stiction under the Stribeck friction for about 10 ms before its replies move, while the loop's torque
goes on rising, so the torque read at the first motion is 15-25 % above F_s on the platform.
"""

from __future__ import annotations

import numpy as np

MIN_PERIODS = 3.0  # CHOSEN: the ripple's periods the cruises must cover for a fit


def fit_ripple(q: np.ndarray, v: np.ndarray, y: np.ndarray, n: float) -> tuple[float, float, float]:
    """Least squares y = c + d sgn(v) + s sin(n q) + k cos(n q) over the cruise rows (q, v the joint's
    angle and reference velocity, y its tau - G0): (a, b, rms) of the ripple r_hat = a sin + b cos, which
    is minus the loop's (module docstring)."""
    if n <= 0.0:
        raise ValueError("the ripple's periods per revolution must be > 0 (the motor's pole pairs x gear)")
    span = float(q.max() - q.min()) if q.size else 0.0
    if span * n / (2.0 * np.pi) < MIN_PERIODS:
        raise ValueError(
            f"the cruises cover {span * n / (2.0 * np.pi):.2g} of the ripple's periods; at least"
            f" {MIN_PERIODS:g} are needed (a wider --band)"
        )
    A = np.stack([np.ones_like(q), np.sign(v), np.sin(n * q), np.cos(n * q)], axis=1)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ coef
    return -float(coef[2]), -float(coef[3]), float(np.sqrt((res**2).mean()))
