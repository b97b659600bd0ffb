"""Requests and the state machine, on the loop's thread: the Request a caller waits on, and the mixin that
takes one per cycle (an e-stop before anything else waiting) and carries it out: enable, disable, start,
stop, estop, reset, shutdown, and a lost service process. Any failed check ends in ``_fault``: zero
torque to every joint, then exit motor mode.

States: IDLE (motors disabled, replies read) -> HOLD (enabled, tracking the position captured at enable)
-> RUNNING (tracking a plan, entered through an approach move) -> STOPPING (smooth stop) -> HOLD; any
failed check -> FAULT, latched until ``reset``.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

from ndoarm.bus import BUS_FAULT_STATES
from ndoarm.control.controllers import ArmState
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.machine import Event, RefusedError
from ndoarm.daemon.motion import ZERO3
from ndoarm.daemon.safety import ACTIVE

EXIT_SERVICE_LOST = 6  # ndod's exit code when its service process died
MAX_PENDING = 64  # requests taken off the queue per cycle to look for an e-stop among them


class Request:
    __slots__ = ("args", "done", "error", "kind", "on_done", "result")

    def __init__(self, kind: str, args: dict[str, Any], on_done: Callable[[Request], None] | None = None):
        self.kind = kind
        self.args = args
        self.done = threading.Event()
        self.on_done = on_done
        self.result: Any = None
        self.error: RequestError | None = None

    def finish(self) -> None:
        if self.on_done is not None:
            self.on_done(self)
        self.done.set()


class RequestHandling:
    """The loop's request side (a mixin of Daemon: it acts on the loop's own state)."""

    requests: queue.SimpleQueue[Request]

    def _poll_request(self) -> list[tuple[int, bytes]] | None:
        if self.link is not None:
            self.link.pump(self)
        pend = self._pending
        while len(pend) < MAX_PENDING:
            try:
                pend.append(self.requests.get_nowait())
            except queue.Empty:
                break
        if not pend:
            return None
        req = next((r for r in pend if r.kind == "estop"), pend[0])
        pend.remove(req)
        frames: list[tuple[int, bytes]] | None = None
        try:
            frames, req.result = self._handle(req)
        except RequestError as exc:
            req.error = exc
        finally:
            req.finish()
        return frames

    def _go(self, event: Event, why: str = "") -> None:
        """A state change, through the one table (daemon/machine.py)."""
        self.machine.fire(event, why, self.k)

    def _guard(self, event: Event) -> None:
        """The table's guard for a request: RequestError bad_state naming what it needs."""
        try:
            self.machine.check(event)
        except RefusedError as exc:
            raise RequestError("bad_state", str(exc)) from None

    def _handle(self, req: Request) -> tuple[list[tuple[int, bytes]] | None, Any]:
        kind, a = req.kind, req.args
        s = self.state
        if kind == "estop":
            frames = self._fault("estop: requested by operator")
            self.bus.purge()  # stale replies must not be mistaken for fresh ones
            return frames, {"state": self.state.name}
        if kind == "enable":
            self._guard(Event.ENABLE)
            fb = self.feedback
            why = (
                self.safety.check_enable(
                    fb.position(),
                    fb.ages,
                    fb.faults,
                    fb.have,
                    fb.temperature,
                    self.cal.homed(),
                )
                or fb.inconsistency
                or (f"the bus is {self.bus.state}" if self.bus.state in BUS_FAULT_STATES else None)
            )
            if why:
                raise RequestError("refused", f"not enabling: {why}")
            unhomed = self.cal.unhomed()
            if unhomed:
                names = ", ".join(f"{i} ({self.cfg.joints[i].name}, {self.cal.method(i)})" for i in unhomed)
                raise RequestError(
                    "refused",
                    f"not enabling: joints {names} are not homed in this motor power cycle: ndoctl home",
                )
            q = fb.position()
            self.motion.hold(q)
            self.governor.reset(q)
            self.safety.reset_saturation()
            self.controller.reset(ArmState(q, fb.velocity()))
            self._go(Event.ENABLE)
            return [self.codec.special(i, "enter") for i in range(3)], {"state": "HOLD", "hold_q": list(q)}
        if kind == "disable":
            self._guard(Event.DISABLE)
            self.motion.clear()
            self.seek = self.stream = None
            self._go(Event.DISABLE)
            return self._zero_and_exit(), {"state": "IDLE"}
        if kind == "start":
            self._guard(Event.START)
            if tuple(a["from_q"]) != self.motion.hold_q:
                raise RequestError("retry", "the hold position changed while the plan was built; start again")
            self.motion.run(a["plan"], a["approach_n"], a["name"], self.k)
            self._go(Event.START, f"start {a['name']}")
            return None, {"state": "RUNNING", "trajectory": a["name"], "approach_s": a["approach_n"] * self.T}
        if kind == "stop":
            self._guard(Event.STOP)
            stop_s = self.motion.begin_stop(self.k, self.cfg.safety.stop_time_s)
            self._go(Event.STOP)
            return None, {"state": "STOPPING", "stop_s": stop_s}
        if kind == "reset":
            self._guard(Event.RESET)
            self.fault_reason = ""
            self._go(Event.RESET)
            return None, {"state": "IDLE"}
        if kind == "gains_show":
            return self._gains_show()
        if kind == "gains_set":
            return self._gains_set(a)
        if kind == "setpoint":
            return self._setpoint(a)
        if kind == "stream_begin":
            return self._stream_begin()
        if kind == "stream_end":
            return self._stream_end()
        if kind == "home":
            return self._home(a)
        if kind == "zero":
            return self._zero(a)
        if kind == "clear_faults":
            return self._clear_faults()
        if kind == "service_lost":  # nobody can reach the daemon (nor e-stop it) through its socket
            frames = self._fault("service_lost: the control socket's process died") if s in ACTIVE else None
            self.exit_code = EXIT_SERVICE_LOST
            self._stop_loop.set()
            return frames, None
        if kind == "shutdown":
            frames = self._zero_and_exit() if s in ACTIVE else None
            if s in ACTIVE:
                why = a.get("why", "shutdown")
                self._go(Event.SHUTDOWN, why)
                self.log.info("final_frames", why=why, frames="zero torque then exit motor mode, every joint")
            self._stop_loop.set()
            return frames, {"state": self.state.name}
        raise RequestError("unknown_request", f"unknown request {kind!r}")

    def _fault(self, reason: str) -> list[tuple[int, bytes]]:
        self.fault_reason = reason
        self.fault_k = self.k
        self.safety.counters.faults += 1
        self.motion.clear()
        self.seek = self.stream = None
        self._go(Event.FAULT, reason)
        fb = self.feedback
        self.log.error("fault", reason=reason, k=self.k, q=list(fb.q), ages=list(fb.ages))
        return self._zero_and_exit()

    def _zero_and_exit(self) -> list[tuple[int, bytes]]:
        """Zero torque at once, then exit motor mode (the order matters: a motor that misses the exit frame
        still holds zero torque)."""
        self.tau = ZERO3
        return [self.codec.encode_torque(i, 0.0) for i in range(3)] + [
            self.codec.special(i, "exit") for i in range(3)
        ]

    def _fail_pending(self) -> None:
        while True:
            try:
                self._pending.append(self.requests.get_nowait())
            except queue.Empty:
                break
        while self._pending:
            req = self._pending.popleft()
            req.error = RequestError("not_running", "the control loop has stopped")
            req.finish()
