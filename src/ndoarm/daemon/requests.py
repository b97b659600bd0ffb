"""Requests, on the loop's thread: the Request a caller waits on, and the desk that takes one per cycle
(an e-stop before anything else waiting) and carries it out: enable, disable, start, stop, estop, reset,
shutdown, a lost service process here; homing, streaming and gains by their desks. The state changes
through the daemon's machine (daemon/machine.py). Any failed check ends in ``Daemon.fault``: zero
torque to every joint, then exit motor mode.

States: IDLE (motors disabled, replies read) -> HOLD (enabled, tracking the position captured at enable)
-> RUNNING (tracking a plan, entered through an approach move) -> STOPPING (smooth stop) -> HOLD; any
failed check -> FAULT, latched until ``reset``.
"""

from __future__ import annotations

import queue
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from ndoarm.bus import BUS_FAULT_STATES
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.machine import Event
from ndoarm.daemon.safety import ACTIVE, State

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


class RequestDesk:
    """The requests of the daemon ``d``: the queue callers put them on, one taken per cycle (an e-stop
    before anything else waiting), each carried out here or by the desk that owns what it changes
    (homing, streaming, gains), the state changed through the daemon's machine."""

    def __init__(self, d: Any) -> None:
        self.d = d
        self.queue: queue.SimpleQueue[Request] = queue.SimpleQueue()
        self.pending: deque[Request] = deque()

    def poll(self) -> list[tuple[int, bytes]] | None:
        pend, q = self.pending, self.queue
        while len(pend) < MAX_PENDING and not q.empty():  # the loop is the one taker: not empty, an item
            pend.append(q.get_nowait())
        if not pend:
            return None
        req = next((r for r in pend if r.kind == "estop"), pend[0])
        pend.remove(req)
        frames: list[tuple[int, bytes]] | None = None
        try:
            frames, req.result = self.handle(req)
        except RequestError as exc:
            req.error = exc
        finally:
            req.finish()
        return frames

    def handle(self, req: Request) -> tuple[list[tuple[int, bytes]] | None, Any]:
        d = self.d
        kind, a = req.kind, req.args
        s = d.state
        if kind == "estop":
            frames = d.fault("estop: requested by operator")
            d.purge = True  # the shell drops the receive queue: stale replies must not pass as fresh
            return frames, {"state": d.state.name}
        if kind == "enable":
            d.guard(Event.ENABLE)
            fb = d.feedback
            why = (
                d.safety.check_enable(
                    fb.position(),
                    fb.ages,
                    fb.faults,
                    fb.have,
                    fb.temperature,
                    d.cal.homed(),
                )
                or fb.inconsistency
                or (f"the bus is {d.bus_state}" if d.bus_state in BUS_FAULT_STATES else None)
            )
            if why:
                raise RequestError("refused", f"not enabling: {why}")
            unhomed = d.cal.unhomed()
            if unhomed:
                names = ", ".join(f"{i} ({d.cfg.joints[i].name}, {d.cal.method(i)})" for i in unhomed)
                raise RequestError(
                    "refused",
                    f"not enabling: joints {names} are not homed in this motor power cycle: ndoctl home",
                )
            q = fb.position()
            d.hold_here(q)
            d.go(Event.ENABLE)
            return [d.codec.special(i, "enter") for i in range(3)], {"state": "HOLD", "hold_q": list(q)}
        if kind == "disable":
            d.guard(Event.DISABLE)
            d.end_sources()
            d.go(Event.DISABLE)
            return d.zero_and_exit(), {"state": "IDLE"}
        if kind == "start":
            d.guard(Event.START)
            if tuple(a["from_q"]) != d.motion.hold_q:
                raise RequestError("retry", "the hold position changed while the plan was built; start again")
            d.motion.run(a["plan"], a["approach_n"], a["name"], d.k)
            d.go(Event.START, f"start {a['name']}")
            return None, {"state": "RUNNING", "trajectory": a["name"], "approach_s": a["approach_n"] * d.T}
        if kind == "stop":
            d.guard(Event.STOP)
            if s == State.STREAMING:  # the operator's stop ends a stream as stream_end does
                return d.streams.end("stop")
            stop_s = d.motion.begin_stop(d.k, d.cfg.safety.stop_time_s)
            d.go(Event.STOP)
            return None, {"state": "STOPPING", "stop_s": stop_s}
        if kind == "reset":
            d.guard(Event.RESET)
            d.fault_reason = ""
            d.go(Event.RESET)
            return None, {"state": "IDLE"}
        if kind == "gains_show":
            return d.gains_desk.show()
        if kind == "gains_set":
            return d.gains_desk.set(a)
        if kind == "setpoint":
            return d.streams.setpoint(a)
        if kind == "stream_begin":
            return d.streams.begin()
        if kind == "stream_end":
            return d.streams.end()
        if kind == "home":
            return d.homing.home(a)
        if kind == "zero":
            return d.homing.zero(a)
        if kind == "clear_faults":
            return d.homing.clear_faults()
        if kind == "service_lost":  # nobody can reach the daemon (nor e-stop it) through its socket
            frames = d.fault("service_lost: the control socket's process died") if s in ACTIVE else None
            d.exit_code = EXIT_SERVICE_LOST
            d._stop_loop.set()
            return frames, None
        if kind == "shutdown":
            frames = d.zero_and_exit() if s in ACTIVE else None
            if s in ACTIVE:
                why = a.get("why", "shutdown")
                d.go(Event.SHUTDOWN, why)
                d.log.info("final_frames", why=why, frames="zero torque then exit motor mode, every joint")
            d._stop_loop.set()
            return frames, {"state": d.state.name}
        raise RequestError("unknown_request", f"unknown request {kind!r}")

    def fail_pending(self) -> None:
        while True:
            try:
                self.pending.append(self.queue.get_nowait())
            except queue.Empty:
                break
        while self.pending:
            req = self.pending.popleft()
            req.error = RequestError("not_running", "the control loop has stopped")
            req.finish()
