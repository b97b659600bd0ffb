"""The loop's runtime-gains desk: show the controller's gains, and apply a change
validated by daemon/gains.py (every key within its bound, control/bounds.py); only in IDLE, HOLD or
FAULT (never while the arm follows a motion).

Before it is applied, the candidate law is evaluated on the current state, and on it with a trial step
of ``TRIAL_STEP`` on every joint (the running controller untouched): a change that would command a
torque at or beyond the torque limit there is refused with the figure. Applied, it is bumpless: the new
law takes over the observer's state where the observer is unchanged, else an observer re-initialized at
the current estimate D-hat (no step in the torque from it), and the torque history; and its torque ramps
in (``ramp_in``): over ``GAINS_RAMP_S`` the torque sent is (1 - a) tau_old + a tau_new, a rising
linearly from 1/n to 1 over the n controller steps, both laws (feed-forward included) evaluated on the
same state and D-hat. Observer changes are not ramped (the re-initialization at D-hat is their
bumpless step); a torque limit applies at once (it is a clamp)."""

from __future__ import annotations

import math
from typing import Any

from ndoarm.control.base import ArmState, Controller, RefSample
from ndoarm.control.controllers import make_controller
from ndoarm.control.feedback import friction_model
from ndoarm.control.gains import ControllerConfig
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.gains import as_section
from ndoarm.daemon.machine import Event
from ndoarm.daemon.safety import State
from ndoarm.motor.joints import reply_lsb

GAINS_RAMP_S = 0.2  # CHOSEN: s over which a change's torque law ramps in (200 steps at 1 kHz)
# CHOSEN: rad, the saturation check's trial step on every joint (26 position LSBs of an AK80-9, a
# small push in HOLD): a change that saturates there would slam the joint at the first disturbance
TRIAL_STEP = 0.01
_ZERO = (0.0, 0.0, 0.0)


def _ff(c: Controller, qd_ref: tuple[float, float, float]) -> tuple[float, float, float]:
    f = c.ff
    return _ZERO if f is None else friction_model(f.coulomb, f.viscous, f.band, qd_ref)


def ramp_in(new: Controller, old: Controller, duration_s: float = GAINS_RAMP_S) -> int:
    """Make ``new``'s torque ramp in from ``old``'s over ``duration_s``: for its next n steps its law
    (an instance attribute over the class's ``_law``, removed at the end) returns
    L_new + (1 - a) (T_old - T_new), T = L + F_hat(qd_ref), so that the torque it sends,
    L + F_hat_new, is (1 - a) T_old + a T_new; a = k / n at the k-th step. ``old`` is not stepped again;
    its own ramp, if it had one, goes on inside this one. Returns n."""
    n = max(1, round(duration_s * new.cfg.rate_hz))
    law_new, law_old = new._law, old._law
    k = 0

    def blend(t: Any, cqd: Any, state: ArmState, ref: RefSample, dhat: Any) -> tuple[float, float, float]:
        nonlocal k, law_old
        k += 1
        ln = law_new(t, cqd, state, ref, dhat)
        if k >= n:
            new.__dict__.pop("_law", None)  # the new law alone from the next step
            law_old = law_new  # drop the old controller
            return ln
        lo = law_old(t, cqd, state, ref, dhat)
        fo, fn = _ff(old, ref.qd), _ff(new, ref.qd)
        w = 1.0 - k / n
        return (
            ln[0] + w * (lo[0] + fo[0] - ln[0] - fn[0]),
            ln[1] + w * (lo[1] + fo[1] - ln[1] - fn[1]),
            ln[2] + w * (lo[2] + fo[2] - ln[2] - fn[2]),
        )

    if n > 1:
        new.__dict__["_law"] = blend
    return n


class GainDesk:
    """Shows and changes the controller of the daemon ``d`` (its cfg, controller, feedback, motion,
    machine, tau, log, k)."""

    def __init__(self, d: Any) -> None:
        self.d = d

    def show(self) -> tuple[None, Any]:
        return None, {"controller": self.d.controller.name, "gains": as_section(self.d.controller.cfg)}

    def set(self, a: dict[str, Any]) -> tuple[None, Any]:
        self.d.guard(Event.GAINS_SET)
        new_cfg: ControllerConfig = a["config"]
        old = self.d.controller
        new = make_controller(new_cfg, self.d.cfg.arm, reply_lsb=reply_lsb(self.d.cfg.joints))
        if new.payload is not None and old.payload is not None:  # the model with its payload (8q), before
            new.carry_payload(old)  # the torque check below
        why = self._saturates(new, old)
        if why is not None:
            raise RequestError("bad_argument", f"gains: {why}; refused, nothing changed")
        if new.observer is not None and old.observer is not None and new_cfg.observer == old.cfg.observer:
            new.observer = old.observer  # the same observer: its state goes on as it was
        elif new.observer is not None:
            qd = self.d.feedback.velocity()
            qd = qd if all(x == x for x in qd) else (0.0, 0.0, 0.0)
            new.observer.reset(qd, old.last_dhat)  # re-initialized at the current estimate
        new.carry_from(old)
        ramp_in(new, old)
        self.d.controller = new
        diff = a.get("diff", {})
        self.d.log.info("gains", changed={k: {"old": o, "new": n} for k, (o, n) in diff.items()}, k=self.d.k)
        changed = {k: [o, n] for k, (o, n) in diff.items()}
        return None, {"changed": changed, "state": self.d.state.name, "k": self.d.k}

    def _saturates(self, new: Controller, old: Controller) -> str | None:
        """Where the candidate's torque reaches its limit at the current state (HOLD: the held reference
        and the running D-hat; IDLE / FAULT: the pose the next enable holds, D-hat 0), also with a trial
        step of +-TRIAL_STEP on every joint; None if nowhere. Nothing of ``old`` changes."""
        q, qd = self.d.feedback.position(), self.d.feedback.velocity()
        if not all(math.isfinite(x) for x in q):
            return None  # no state to judge by (no replies yet): enable refuses until there is
        qd = qd if all(math.isfinite(x) for x in qd) else _ZERO
        if self.d.state == State.HOLD:
            ref: RefSample = self.d.motion.ref
            fo = _ff(old, ref.qd)
            dh = old.last_dhat
            dhat = (dh[0] + fo[0], dh[1] + fo[1], dh[2] + fo[2])  # the observer's D-hat (8i)
        else:
            ref, dhat = RefSample(q, _ZERO, _ZERO), _ZERO
        lim = [min(a, b) for a, b in zip(new.tau_limit, self.d.cfg.safety.torque_limit, strict=True)]
        fn = _ff(new, ref.qd)
        for dq in (0.0, TRIAL_STEP, -TRIAL_STEP):
            x = ArmState((q[0] + dq, q[1] + dq, q[2] + dq), qd)
            law = new.law(x, ref, dhat)
            for i in range(3):
                tau = law[i] + fn[i]
                if not abs(tau) < lim[i]:
                    where = f" with a trial step of {dq:+g} rad on every joint" if dq else ""
                    return (
                        f"at the current state{where} the new gains command joint {i} "
                        f"({self.d.cfg.joints[i].name}) {tau:.1f} N m, at or beyond its torque limit "
                        f"{lim[i]:g} N m (now {self.d.tau[i]:.2f} N m)"
                    )
        return None
