"""A daemon's telemetry recording as an offline Trace, so a run over the bus (HIL, or a real arm) is
judged by the same metrics as the offline simulator (docs/controller.md 5.5)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ndoarm.offline.trace import Trace


def trace_from_recording(
    d: dict[str, Any], controller: str, t0: float, t1: float, period: float, has_observer: bool = True
) -> Trace:
    """The rows with t in [t0, t1] (t re-based to t0). The recorded q, qd of cycle k are the reply to
    command k-1, the state at t_{k-1}: they are re-timed by one period so that q(t) is the state at t.
    D (the true disturbance) is not in a recording: it is NaN."""
    t = np.asarray(d["t"], float)
    m = (t >= t0) & (t <= t1)

    def cols(name: str) -> np.ndarray:
        return np.stack([np.asarray(d[f"{name}{j}"], float)[m] for j in (1, 2, 3)], axis=1)

    tt = t[m] - t0
    q_meas, qd_meas = cols("q"), cols("qd")
    # re-time: the state at t is the reply recorded one cycle later
    q = np.stack([np.interp(tt, tt - period, q_meas[:, j]) for j in range(3)], axis=1)
    qd = np.stack([np.interp(tt, tt - period, qd_meas[:, j]) for j in range(3)], axis=1)
    return Trace(
        controller,
        "hil",
        tt,
        q,
        qd,
        cols("q_ref"),
        cols("qd_ref"),
        cols("tau"),
        cols("dhat"),
        np.full_like(q, np.nan),
        cols("s"),
        has_observer=has_observer,
        wall_s=0.0,
    )
