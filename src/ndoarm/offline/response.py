"""The metrics of issue 12 that judge the controller under real feedback (docs/controller.md 5.5), on
traces: tracking after the start-up, D_hat noise, the clean external-torque step, the response at a
velocity reversal and the chatter of a static hold. Pure numpy on Trace arrays."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ndoarm.control.model import Vec3
from ndoarm.offline.trace import Trace

AFTER_S = 1.0  # CHOSEN: tracking is judged after the start-up approach from q0 (0-1 s)
NOISE_WINDOW_S = 0.051  # CHOSEN: D_hat noise = the residual from a centred moving mean this long
NOISE_GUARD_S = 0.15  # CHOSEN: samples this close to a reversal or a step are left out of the noise
STEP_BAND = 0.05  # the clean step's settling band: 5 % of the step
STEP_HORIZON_S = 0.3  # CHOSEN: settling and overshoot are judged over this long after the clean step
VF_HALF_S = 0.025  # v_f(t) = [q(t + 25 ms) - q(t - 25 ms)] / 50 ms (issue 12)
REV_SPEED = 0.1  # rad/s in the new direction ...
REV_DWELL_S = 0.05  # ... held this long
GLITCH_WINDOW = (-0.05, 0.5)  # s around the reference's reversal


def mse_after(tr: Trace, after: float = AFTER_S) -> list[float]:
    m = tr.t >= after
    e = tr.q[m] - tr.q_ref[m]
    return (e**2).mean(axis=0).tolist()


def _reversals(t: np.ndarray, v: np.ndarray, after: float) -> list[int]:
    """Indices where v changes sign (the first sample of the new direction), after ``after``."""
    s = np.sign(v)
    idx = np.nonzero(s[1:] * s[:-1] < 0)[0] + 1
    return [int(i) for i in idx if t[i] >= after]


def _guard(t: np.ndarray, times: list[float], guard: float) -> np.ndarray:
    keep = np.ones(t.shape, bool)
    for x in times:
        keep &= ~((t >= x - guard) & (t <= x + guard))
    return keep


def dhat_noise_rms(tr: Trace, avoid: tuple[float, ...] = ()) -> list[float] | None:
    """RMS of D_hat minus its centred moving mean over NOISE_WINDOW_S, after 1 s, leaving out the samples
    within NOISE_GUARD_S of a reversal of the reference or the measured velocity and of ``avoid`` (the
    step times): what the torque inherits from the estimate's noise, not its tracking."""
    if not tr.has_observer:
        return None
    t = tr.t
    dt = float(np.median(np.diff(t)))
    n = max(3, round(NOISE_WINDOW_S / dt) | 1)
    kernel = np.ones(n) / n
    out = []
    for j in range(3):
        d = tr.dhat[:, j]
        smooth = np.convolve(d, kernel, mode="same")
        times = [t[i] for i in _reversals(t, tr.qd_ref[:, j], 0.0) + _reversals(t, tr.qd[:, j], 0.0)]
        keep = _guard(t, [*times, *avoid], NOISE_GUARD_S) & (t >= AFTER_S)
        keep[: n // 2] = keep[-(n // 2) :] = False
        r = (d - smooth)[keep]
        out.append(float(np.sqrt((r**2).mean())) if r.size else math.nan)
    return out


def clean_step(tr: Trace, time: float, torque: tuple[float, float, float]) -> list[dict[str, float]] | None:
    """D_hat's response to a known step of external torque at ``time`` (mid-motion): settling = time
    from the step until |D_hat - D| stays within 5 % of the step; overshoot = the largest
    (D_hat - D) sgn(step) after it, in % of the step (judged over STEP_HORIZON_S)."""
    if not tr.has_observer:
        return None
    t = tr.t
    i0 = int(np.searchsorted(t, time - 1e-9))
    i1 = int(np.searchsorted(t, time + STEP_HORIZON_S))
    out = []
    for j in range(3):
        jump = torque[j]
        if jump == 0.0:
            out.append({"settling_s": math.nan, "overshoot_pct": math.nan})
            continue
        err = (tr.dhat[i0:i1, j] - tr.D[i0:i1, j]) * math.copysign(1.0, jump)
        outside = np.nonzero(np.abs(err) > STEP_BAND * abs(jump))[0]
        settle = 0.0 if outside.size == 0 else float(t[i0 + min(outside[-1] + 1, err.size - 1)] - time)
        # overshoot: beyond D once D_hat has first crossed into the band from below
        crossed = np.nonzero(err > -STEP_BAND * abs(jump))[0]
        over = 0.0 if crossed.size == 0 else max(0.0, float(err[crossed[0] :].max()))
        out.append({"settling_s": settle, "overshoot_pct": over / abs(jump) * 100.0})
    return out


def _vf(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    return (np.interp(t + VF_HALF_S, t, q) - np.interp(t - VF_HALF_S, t, q)) / (2 * VF_HALF_S)


def _first_held(t: np.ndarray, ok: np.ndarray, start: int) -> float | None:
    """The first time at or after index ``start`` from which ``ok`` holds for REV_DWELL_S."""
    i = start
    n = t.size
    while i < n:
        if ok[i]:
            j = int(np.searchsorted(t, t[i] + REV_DWELL_S))
            if j >= n:
                return None
            bad = np.nonzero(~ok[i:j])[0]
            if bad.size == 0:
                return float(t[i])
            i += int(bad[-1]) + 1
        else:
            i += 1
    return None


def reversal(tr: Trace, after: float = AFTER_S) -> dict[str, list[float | None]]:
    """Per joint: the median response time (ms) at reversals of qd_ref after ``after`` (t_act - t_ref,
    where each first reaches 0.1 rad/s in the new direction of its 50 ms-centred-difference velocity and
    stays there 50 ms) and the largest |e| (mrad) over [t_r - 0.05, t_r + 0.5] s (the glitch), and
    each reversal's glitch in order (``reversal_glitches_mrad``: whether it grows across reversals)."""
    t = tr.t
    resp: list[float | None] = []
    glitch: list[float | None] = []
    each: list[list[float]] = []
    for j in range(3):
        vr = _vf(t, tr.q_ref[:, j])
        va = _vf(t, tr.q[:, j])
        e = np.abs(tr.q[:, j] - tr.q_ref[:, j])
        rs, gs = [], []
        for i in _reversals(t, tr.qd_ref[:, j], after):
            sg = math.copysign(1.0, tr.qd_ref[i, j])
            tref = _first_held(t, sg * vr >= REV_SPEED, i)
            tact = _first_held(t, sg * va >= REV_SPEED, max(0, int(np.searchsorted(t, t[i] - 0.05))))
            if tref is not None and tact is not None:
                rs.append((tact - tref) * 1e3)
            w = (t >= t[i] + GLITCH_WINDOW[0]) & (t <= t[i] + GLITCH_WINDOW[1])
            if t[i] + GLITCH_WINDOW[1] <= t[-1]:
                gs.append(float(e[w].max()) * 1e3)
        resp.append(float(np.median(rs)) if rs else None)
        glitch.append(max(gs) if gs else None)
        each.append(gs)
    return {"reversal_response_ms": resp, "reversal_glitch_mrad": glitch, "reversal_glitches_mrad": each}


def _sign_changes(r: np.ndarray, h: float) -> int:
    """Sign changes of r counted between its samples beyond +-h (h = 0: every sign change)."""
    beyond = np.sign(r[np.abs(r) > h])
    return int(np.count_nonzero(beyond[1:] != beyond[:-1]))


def hold_chatter(tr: Trace, lsb: Vec3 | None = None, last_s: float = 2.0) -> list[dict[str, float]]:
    """Over the last ``last_s`` of a static hold, per joint, for r = tau - mean(tau): sign changes per
    second and peak-to-peak (N m). With ``lsb`` (the torque frame's resolution per joint), a sign change
    counts once r has swung beyond half an LSB on the other side (a change the frame can carry; a wiggle
    within it does not change the code sent); ``sign_changes_raw_per_s`` counts every one."""
    m = tr.t >= tr.t[-1] - last_s
    span = float(tr.t[m][-1] - tr.t[m][0])
    out = []
    for j in range(3):
        r = tr.tau[m, j] - tr.tau[m, j].mean()
        h = 0.5 * lsb[j] if lsb is not None else 0.0
        out.append(
            {
                "sign_changes_per_s": _sign_changes(r, h) / span,
                "sign_changes_raw_per_s": _sign_changes(r, 0.0) / span,
                "peak_to_peak": float(r.max() - r.min()),
            }
        )
    return out


def summary(
    tr: Trace, step: Trace | None, hold: Trace | None, step_spec: Any, torque_lsb: Vec3 | None = None
) -> dict[str, Any]:
    """The issue-12 metrics of a run, its clean-step run and its hold run."""
    out: dict[str, Any] = {
        "mse_after_1s": mse_after(tr),
        "dhat_noise_rms": dhat_noise_rms(tr),
        **{k: v for k, v in reversal(tr).items() if k != "reversal_glitches_mrad"},
    }
    out["clean_step"] = None if step is None else clean_step(step, step_spec[0], step_spec[1])
    out["hold_chatter"] = None if hold is None else hold_chatter(hold, torque_lsb)
    return out
