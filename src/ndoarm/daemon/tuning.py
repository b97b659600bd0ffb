"""The loop's runtime-gains side (a mixin of Daemon): show the controller's gains, and apply a change
validated by daemon/gains.py, bumplessly: the new law takes over the observer's state where its gain is
unchanged, else an observer re-initialized at the current estimate D-hat (no step in the torque from
it), and the torque history; only in IDLE, HOLD or FAULT (never while the arm follows a motion)."""

from __future__ import annotations

from typing import Any

from ndoarm.control.controllers import make_controller
from ndoarm.control.gains import ControllerConfig
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.gains import as_section, change
from ndoarm.daemon.safety import State
from ndoarm.motor.joints import reply_lsb

SAFE_STATES = (State.IDLE, State.HOLD, State.FAULT)


class GainRequests:
    """Needs the Daemon's cfg, controller, feedback, state, log, k."""

    def _gains_show(self) -> tuple[None, Any]:
        return None, {"controller": self.controller.name, "gains": as_section(self.controller.cfg)}

    def _gains_set(self, a: dict[str, Any]) -> tuple[None, Any]:
        if self.state not in SAFE_STATES:
            raise RequestError(
                "bad_state",
                f"gains change in IDLE, HOLD or FAULT, the daemon is {self.state.name}: stop first",
            )
        new_cfg: ControllerConfig = a["config"]
        old = self.controller
        new = make_controller(new_cfg, self.cfg.arm, reply_lsb=reply_lsb(self.cfg.joints))
        if new.observer is not None and old.observer is not None and new_cfg.observer == old.cfg.observer:
            new.observer = old.observer  # the same observer: its state goes on as it was
        elif new.observer is not None:
            qd = self.feedback.velocity()
            qd = qd if all(x == x for x in qd) else (0.0, 0.0, 0.0)
            new.observer.reset(qd, old.last_dhat)  # re-initialized at the current estimate
        new.carry_from(old)
        self.controller = new
        diff = a.get("diff", {})
        self.log.info("gains", changed={k: {"old": o, "new": n} for k, (o, n) in diff.items()}, k=self.k)
        changed = {k: [o, n] for k, (o, n) in diff.items()}
        return None, {"changed": changed, "state": self.state.name, "k": self.k}

    def gains(self, changes: dict[str, Any]) -> Any:
        """In-process: validate ``changes`` ({"reaching.k2": [..], ...}) as ndod's service does, apply."""
        c = self.controller.cfg
        new, diff, ev = change(c, changes, self.cfg.safety.torque_limit, self.cfg.arm.scaled(c.hbar))
        res = self._call("gains_set", config=new, diff=diff)
        return {**res, "observer_eigenvalues": ev}
