"""A pre-sampled reference against the limits: positions, velocities, accelerations, and the torque the
nominal model needs. Pure."""

from __future__ import annotations

from typing import Any

import numpy as np

from ndoarm.control.model import consts, coriolis_times, mass_times, terms
from ndoarm.trajectory.envelope import Envelope, first_outside
from ndoarm.trajectory.sources import Sampled, TrajectoryError


def validate(tr: Sampled, safety: Any, nominal: Any, start: Any = None) -> None:
    """Limits on the pre-sampled reference: positions, velocities, accelerations, the motion envelope
    the governor enforces (trajectory/envelope.py: jerk, continuity, the governed range and the stopping
    distance from every sample; ``start``: the pose at rest it starts from), and the torque the nominal
    model needs (M0 qdd + C0 qd + G0 within ``torque_margin`` of the torque limit)."""
    for name, arr in (("position", tr.q), ("velocity", tr.qd), ("acceleration", tr.qdd)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            k, j = bad[0]
            raise TrajectoryError(
                f"{tr.name}: t={k * tr.period:.3f} s joint {j + 1}: {name} is not finite", t=k * tr.period
            )
    for j in range(3):
        lo, hi = safety.position_limits[j]
        out = np.nonzero((tr.q[:, j] < lo) | (tr.q[:, j] > hi))[0]
        if out.size:
            k = out[0]
            raise TrajectoryError(
                f"{tr.name}: t={k * tr.period:.3f} s joint {j + 1}: position {tr.q[k, j]:.4f} rad"
                f" outside [{lo:g}, {hi:g}]",
                t=k * tr.period,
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
                    f" over the limit {lim:g}",
                    t=k * tr.period,
                )
    bad = first_outside(Envelope.of(safety, tr.period), tr.q, tr.qd, tr.qdd, start)
    if bad is not None:
        k, j, why = bad
        raise TrajectoryError(f"{tr.name}: t={k * tr.period:.3f} s joint {j + 1}: {why}", t=k * tr.period)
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
                    " (too fast or too far)",
                    t=k * tr.period,
                )
