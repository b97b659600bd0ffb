"""A pre-sampled reference against the limits: positions, velocities, accelerations, and the torque the
nominal model needs. Pure."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ndoarm.control.model import consts, coriolis_times, mass_times, terms
from ndoarm.trajectory.envelope import EPS, Envelope, safe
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


def first_outside(
    env: Envelope, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, start: Sequence[float] | None = None
) -> tuple[int, int, str] | None:
    """The first sample (index, joint, why) a governor would not pass unchanged, or None. ``start``: the
    pose at rest the plan starts from (its first sample is checked against it); else the first sample is
    taken as given. Vectorised for the bounds and continuity; the stop's extent is exact per sample."""
    T = env.period
    for j, e in enumerate(env.joints):
        if start is not None:  # the plan's first sample against the pose at rest it starts from
            P = np.concatenate([[float(start[j])], q[:, j]])
            V = np.concatenate([[0.0], qd[:, j]])
            Acc = np.concatenate([[0.0], qdd[:, j]])
            off = 0
        else:  # the first sample as given
            P, V, Acc = q[:, j], qd[:, j], qdd[:, j]
            off = 1
        p, v, a, pp, pv, pa = P[:-1], V[:-1], Acc[:-1], P[1:], V[1:], Acc[1:]
        checks = (
            (np.abs(pv) > e.v + EPS, f"velocity beyond {e.v:g} rad/s"),
            (np.abs(pa) > e.a + EPS, f"acceleration beyond {e.a:g} rad/s^2"),
            (np.abs(pa - a) > e.j * T + EPS, f"jerk beyond {e.j:g} rad/s^3"),
            (~(np.isfinite(pp) & np.isfinite(pv) & np.isfinite(pa)), "not finite"),
            (
                (np.abs(pv - v) > e.a * T + EPS) | (np.abs(pp - p) > e.v * T + EPS),
                "moves faster between samples than the velocity or acceleration limit",
            ),
            (
                (np.abs(pv - v - (a + pa) * T / 2) > e.j * T * T / 2 + EPS)
                | (np.abs(pp - p - v * T - (2 * a + pa) * T * T / 6) > e.j * T**3 / 6 + EPS),
                "a jump (position or velocity not continuous with the sample before)",
            ),
            (
                (pp < e.lo - EPS) | (pp > e.hi + EPS),
                f"position outside [{e.lo:g}, {e.hi:g}] (limits less margin)",
            ),
        )
        bad = [(int(np.argmax(m)), why) for m, why in checks if m.any()]
        # the stop from each sample: a conservative screen first (|v| + a^2/2J over the longest stop
        # time), the exact extent only where the screen cannot tell
        s = np.abs(pv) + pa * pa / (2 * e.j)
        t_stop = np.abs(pa) / e.j + s / e.a + 2 * e.a / e.j
        reach = s * t_stop
        near = np.nonzero((pp - reach < e.lo) | (pp + reach > e.hi) | (s > e.v))[0]
        for k in near:
            if not safe(e, e.lo, e.hi, float(pp[k]), float(pv[k]), float(pa[k])):
                bad.append((int(k), f"cannot stop inside [{e.lo:g}, {e.hi:g}] from it (stopping distance)"))
                break
        if start is None:  # the first sample's own bounds
            e0 = (
                (abs(V[0]) > e.v + EPS) or (abs(Acc[0]) > e.a + EPS) or not (e.lo - EPS <= P[0] <= e.hi + EPS)
            )
            if e0 or not safe(e, e.lo, e.hi, float(P[0]), float(V[0]), float(Acc[0])):
                bad.append(
                    (
                        -1,
                        "outside the envelope (position within limits less margin, velocity,"
                        " acceleration, stopping distance)",
                    )
                )
        if bad:
            k, why = min(bad)
            return k + off, j, why
    return None
