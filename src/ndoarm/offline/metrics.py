"""The comparison's metrics (docs/controller.md decision 7): eq. 31 MSE, the disturbance step's settling
and overshoot, stability."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ndoarm.offline.trace import Trace

MSE_START_S = 0.245  # FOUND: the tracking error is sampled after 0.245 s (eq. 31)
MSE_SAMPLES = 500  # FOUND: N = 500
STEP_SEARCH = (1.45, 1.75)  # window searched for the disturbance step near 1.57 s (FOUND time)
STEP_HORIZON_S = 0.2  # CHOSEN: settling/overshoot are judged over this long after the step
SETTLE_BAND = 0.05  # 5 % settling (decision 7)


def nan_as_inf(v: float) -> float:
    """A diverged run's NaN as the worst value (max() and the median would keep or drop it by order)."""
    return math.inf if v != v else v


def _step_response(tr: Trace, j: int) -> tuple[float, float] | None:
    """5 % settling time (s) and overshoot (% of the jump) of D_hat after the disturbance step near
    1.57 s; None when there is no observer or no step.

    The step is the Coulomb flip at the velocity reversal (controller.md 2.2); a joint's velocity can
    cross zero more than once, so the step spans every sample in STEP_SEARCH whose jump of D is at least
    half the largest. Jump J = D after the last flip - D before the first; settling = time from the first
    flip until |D_hat - D| stays within 5 % of |J| (judged over STEP_HORIZON_S); overshoot = largest
    (D_hat - D) sgn(J) after the last flip, in % of |J|.
    """
    if not tr.has_observer or not np.isfinite(tr.D).all():  # D unknown: a recording (offline/recording.py)
        return None
    t = tr.t
    i0, i1 = (int(i) for i in np.searchsorted(t, STEP_SEARCH))
    dD = np.abs(np.diff(tr.D[i0:i1, j]))
    if dD.size == 0 or dD.max() < 1e-9:
        return None
    flips = np.nonzero(dD >= 0.5 * dD.max())[0]
    ia = i0 + int(flips[0]) + 1  # first sample after the first flip
    ib = i0 + int(flips[-1]) + 1  # first sample after the last flip
    if ib >= t.size or t[ib] + STEP_HORIZON_S > t[-1]:  # the run ends before the judging horizon
        return None
    jump = tr.D[ib, j] - tr.D[ia - 1, j]
    if abs(jump) < 1e-9:
        return None
    iend = int(np.searchsorted(t, t[ib] + STEP_HORIZON_S))
    err = (tr.dhat[ia:iend, j] - tr.D[ia:iend, j]) * math.copysign(1.0, jump)
    outside = np.nonzero(np.abs(err) > SETTLE_BAND * abs(jump))[0]
    settle = 0.0 if outside.size == 0 else float(t[ia + outside[-1] + 1] - t[ia - 1])
    overshoot = max(0.0, float(err[ib - ia :].max())) / abs(jump) * 100.0
    return settle, overshoot


def _stable(t: np.ndarray, e: np.ndarray, finite: bool) -> bool:
    """Bounded and not growing: finite, |e| < pi after 1 s, and the largest |e| of the last fifth of the
    run at most 1.5 x (+1 mrad) the largest |e| over 1..3 s (CHOSEN criterion)."""
    if not finite:
        return False
    ae = np.abs(e).max(axis=1)
    early = ae[(t >= 1.0) & (t <= 3.0)].max()
    late = ae[t >= t[-1] * 0.8].max()
    return bool(ae[t >= 1.0].max() < math.pi and late <= 1.5 * early + 1e-3)


def metrics(tr: Trace) -> dict[str, Any]:
    e = tr.q - tr.q_ref
    ts = np.linspace(MSE_START_S, tr.t[-1], MSE_SAMPLES)
    es = np.stack([np.interp(ts, tr.t, e[:, j]) for j in range(3)], axis=1)
    mse = (es**2).mean(axis=0)  # eq. 31
    after1 = tr.t >= 1.0
    late = tr.t >= MSE_START_S
    tv = np.abs(np.diff(tr.tau[late], axis=0)).sum(axis=0) / (tr.t[-1] - MSE_START_S)
    steps = [_step_response(tr, j) for j in range(3)]
    finite = bool(np.isfinite(tr.q).all() and np.isfinite(tr.tau).all())
    return {
        "mse": mse.tolist(),
        "rms": np.sqrt(mse).tolist(),
        "max_abs_error_after_1s": np.abs(e[after1]).max(axis=0).tolist(),
        "peak_torque": np.abs(tr.tau).max(axis=0).tolist(),
        "peak_torque_after_0245": np.abs(tr.tau[late]).max(axis=0).tolist(),
        "torque_tv": tv.tolist(),
        "ndo_settling_s": None if steps[0] is None else [s[0] if s else None for s in steps],
        "ndo_overshoot_pct": None if steps[0] is None else [s[1] if s else None for s in steps],
        "stable": _stable(tr.t, e, finite),
        "wall_s": tr.wall_s,
    }
