"""ndod's control loop: the 1 kHz cycle, its two pacing modes, the state machine, and the in-process
request API (the service process reaches the same requests through ``link``).

The loop owns the bus, the controller and the state; nothing else runs on its interpreter in ndod (the
control socket, trajectory building and recording streams live in the service process). Requests come
through ``requests`` (polled once per cycle; an e-stop is taken before anything else waiting).

One cycle (``cycle``): read -> request -> reference -> control -> limit -> write -> record.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.daemon.config import DaemonConfig
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.feedback import JointFeedback
from ndoarm.daemon.motion import ZERO3, Motion
from ndoarm.daemon.plans import TrajectoryStore
from ndoarm.model import Vec3
from ndoarm.protocol import Codec, JointReply
from ndoarm.safety import ACTIVE, Safety, State
from ndoarm.telemetry import Ring
from ndoarm.timing import LoopStats, PeriodicTimer, freeze_gc, setup_realtime, unfreeze_gc
from ndoarm.trajectory import Sinusoid, load_waypoints, sample_sinusoid

EXIT_REPEAT_CYCLES = 100  # in IDLE / FAULT, re-send "exit motor mode" this often (a lost frame is retried)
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


class Daemon:
    def __init__(
        self,
        cfg: DaemonConfig,
        bus: Any,
        codec: Codec,
        log: Any,
        *,
        pacing: str | None = None,
        clock: Callable[[], float] = time.monotonic,
        ring: Ring | None = None,
    ) -> None:
        self.cfg = cfg
        self.bus = bus
        self.codec = codec
        self.log = log
        self.pacing = pacing or cfg.timing.pacing
        self.clock = clock
        self.T = cfg.controller.period
        self.controller = make_controller(cfg.controller, cfg.arm)
        self.safety = Safety(cfg.safety, self.T)
        self.feedback = JointFeedback(cfg.safety, self.T)
        self.motion = Motion(self.T)
        self.store = TrajectoryStore(cfg.safety, cfg.arm.scaled(cfg.controller.hbar), self.T)
        self.state = State.IDLE
        self.fault_reason = ""
        self.k = 0
        self.t = 0.0
        self.tau: Vec3 = ZERO3
        self.requests: queue.SimpleQueue[Request] = queue.SimpleQueue()
        self._pending: deque[Request] = deque()
        self.link: Any = None  # the service process's pipes (ndod), pumped once per cycle
        self.ring = ring or Ring(cfg.ring_size)
        self.stats = LoopStats()
        self.timer = PeriodicTimer(self.T, cfg.timing.spin_s)
        self.running = False
        self._stop_loop = threading.Event()
        self._exit_done = threading.Event()
        self._truncated = False
        self.lateness = 0.0
        self.compute = 0.0
        self.loop_span = (math.nan, math.nan)  # monotonic start and end of the clock-paced loop
        self.on_cycle: Callable[[Daemon], None] | None = None  # e.g. the systemd watchdog
        self.exit_code = 0
        self.granted: dict[str, str] = {}
        self.store.add(sample_sinusoid("paper", Sinusoid(), cfg.paper_duration, self.T))

    # joint feedback, as the hooks and tests read it
    q = property(lambda self: self.feedback.q)
    qd = property(lambda self: self.feedback.qd)
    have = property(lambda self: self.feedback.have)
    ages = property(lambda self: self.feedback.ages)
    plan_name = property(lambda self: self.motion.plan_name)
    hold_q = property(lambda self: self.motion.hold_q)

    # ------------------------------------------------------------------------------------------------
    # read

    def _on_frame(self, msg: can.Message, wall: float) -> None:
        if msg.is_error_frame:
            self.bus.counters.error_frames += 1
            return
        r = self.codec.decode(
            msg.arbitration_id, bytes(msg.data), is_extended=msg.is_extended_id, is_remote=msg.is_remote_frame
        )
        if isinstance(r, JointReply):  # a Rejected frame is counted by the codec, never trusted
            self.feedback.on_reply(r, self.bus.stamp(msg), wall)

    def _take(self, wall: float) -> None:
        """Every frame received so far (up to the drain's budget)."""
        for msg in self.bus.drain():
            self._on_frame(msg, wall)
        self._truncated = self._truncated or self.bus.truncated

    def _read(self, wall: float) -> None:
        self._take(wall)
        self.feedback.end_read(self.k, self._truncated)
        self._truncated = False

    # ------------------------------------------------------------------------------------------------
    # requests (on the loop's thread, one per cycle; an e-stop first)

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

    def _set_state(self, s: State, why: str = "") -> None:
        if s != self.state:
            self.log.info("state", old=self.state.name, new=s.name, why=why, k=self.k)
            self.state = s

    def _handle(self, req: Request) -> tuple[list[tuple[int, bytes]] | None, Any]:
        kind, a = req.kind, req.args
        s = self.state
        if kind == "estop":
            frames = self._fault("estop: requested by operator")
            self.bus.purge()  # stale replies must not be mistaken for fresh ones
            return frames, {"state": self.state.name}
        if kind == "enable":
            if s != State.IDLE:
                raise RequestError("bad_state", f"enable needs IDLE, the daemon is {s.name}")
            fb = self.feedback
            why = self.safety.check_enable(fb.position(), fb.ages, fb.faults, fb.have) or fb.inconsistency
            if why:
                raise RequestError("refused", f"not enabling: {why}")
            q = fb.position()
            self.motion.hold(q)
            self.safety.reset_saturation()
            self.controller.reset(ArmState(q, fb.velocity()))
            self._set_state(State.HOLD, "enable")
            return [self.codec.special(i, "enter") for i in range(3)], {"state": "HOLD", "hold_q": list(q)}
        if kind == "disable":
            if s not in ACTIVE:
                raise RequestError(
                    "bad_state", f"disable needs HOLD, RUNNING or STOPPING, the daemon is {s.name}"
                )
            self.motion.clear()
            self._set_state(State.IDLE, "disable")
            return self._zero_and_exit(), {"state": "IDLE"}
        if kind == "start":
            if s != State.HOLD:
                raise RequestError("bad_state", f"start needs HOLD, the daemon is {s.name}")
            if tuple(a["from_q"]) != self.motion.hold_q:
                raise RequestError("retry", "the hold position changed while the plan was built; start again")
            self.motion.run(a["plan"], a["approach_n"], a["name"], self.k)
            self._set_state(State.RUNNING, f"start {a['name']}")
            return None, {"state": "RUNNING", "trajectory": a["name"], "approach_s": a["approach_n"] * self.T}
        if kind == "stop":
            if s != State.RUNNING:
                raise RequestError("bad_state", f"stop needs RUNNING, the daemon is {s.name}")
            stop_s = self.motion.begin_stop(self.k, self.cfg.safety.stop_time_s)
            self._set_state(State.STOPPING, "stop")
            return None, {"state": "STOPPING", "stop_s": stop_s}
        if kind == "reset":
            if s != State.FAULT:
                raise RequestError("bad_state", f"reset clears a FAULT, the daemon is {s.name}")
            self.fault_reason = ""
            self._set_state(State.IDLE, "reset")
            return None, {"state": "IDLE"}
        if kind == "service_lost":  # nobody can reach the daemon (nor e-stop it) through its socket
            frames = self._fault("service_lost: the control socket's process died") if s in ACTIVE else None
            self.exit_code = EXIT_SERVICE_LOST
            self._stop_loop.set()
            return frames, None
        if kind == "shutdown":
            frames = self._zero_and_exit() if s in ACTIVE else None
            if s in ACTIVE:
                why = a.get("why", "shutdown")
                self._set_state(State.IDLE, why)
                self.log.info("final_frames", why=why, frames="zero torque then exit motor mode, every joint")
            self._stop_loop.set()
            return frames, {"state": self.state.name}
        raise RequestError("unknown_request", f"unknown request {kind!r}")

    def _fault(self, reason: str) -> list[tuple[int, bytes]]:
        self.fault_reason = reason
        self.safety.counters.faults += 1
        self.motion.clear()
        self._set_state(State.FAULT, reason)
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

    # ------------------------------------------------------------------------------------------------
    # reference, control and limits

    def _reference(self) -> RefSample:
        ref, event = self.motion.reference(self.k)
        if event and self.state in (State.RUNNING, State.STOPPING):
            self._set_state(State.HOLD, event)
        return ref

    def _control(self, ref: RefSample, wall: float) -> list[tuple[int, bytes]]:
        """Torque from feedback the loop can vouch for, limited; else zero torque, or a FAULT."""
        fb = self.feedback
        q, qd = fb.position(), fb.velocity()
        wall_ages = [wall - x for x in fb.wall_last] if self.pacing == "clock" else None
        sf = self.safety
        why = sf.check_feedback(q, qd, fb.ages, wall_ages, fb.faults, fb.enabled, True) or fb.inconsistency
        if why is None and not fb.all_fresh:
            sf.counters.stale_cycles += 1  # a reply missing or old: no torque from it, zero this cycle
            return self._torque_frames(ZERO3)
        if why is None:
            tau = self.controller.step(ArmState(q, qd), ref)
            why = sf.check_command(q, ref.q, tau, self.state in (State.RUNNING, State.STOPPING))
            if why is None:
                tau = sf.clamp(tau)
                why = sf.check_saturation()
        if why is not None:
            return self._fault(why)
        return self._torque_frames(tau)

    def _torque_frames(self, tau: Vec3) -> list[tuple[int, bytes]]:
        self.tau = tau
        enc = self.codec.encode_torque
        return [enc(0, tau[0]), enc(1, tau[1]), enc(2, tau[2])]

    def _idle_frames(self) -> list[tuple[int, bytes]]:
        """IDLE / FAULT: the motors are disabled; a zero-torque frame is ignored by them but answered, which
        is how their state is read (and is safe if one were still enabled)."""
        if self.k % EXIT_REPEAT_CYCLES == 0 and self.state == State.FAULT:
            self.tau = ZERO3
            return [self.codec.special(i, "exit") for i in range(3)]
        return self._torque_frames(ZERO3)

    # ------------------------------------------------------------------------------------------------
    # write and record

    def _write(self, frames: list[tuple[int, bytes]]) -> None:
        self.feedback.commanded(self.bus.now())
        send = self.bus.send
        for arb, data in frames:
            send(arb, data)

    def _record(self) -> None:
        fb, c, ref = self.feedback, self.controller, self.motion.ref
        self.ring.push(
            (
                self.k,
                self.t,
                int(self.state),
                self.lateness * 1e6,
                self.compute * 1e6,
                *fb.q,
                *fb.qd,
                *ref.q,
                *ref.qd,
                *self.tau,
                *c.last_dhat,
                *c.last_s,
            )
        )

    # ------------------------------------------------------------------------------------------------
    # the cycle

    def cycle(self, wall: float) -> None:
        """One control cycle: read, request, reference, control + limit, write, record."""
        self._read(wall)
        frames = self._poll_request()
        if frames is None:
            ref = self._reference()
            frames = self._control(ref, wall) if self.state in ACTIVE else self._idle_frames()
        self._write(frames)
        self._record()

    # ------------------------------------------------------------------------------------------------
    # the loops

    def run(self, max_cycles: int | None = None, max_time: float | None = None) -> None:
        """The loop, in the calling thread, until ``shutdown`` (or the given bounds). However it ends (a
        request, a signal, an exception), motors that may be enabled get zero torque then exit."""
        rt = self.cfg.timing.rt
        self.granted = setup_realtime(rt, self.log)
        self.running = True
        freeze_gc(rt.gc_freeze)
        self.log.info("loop_started", pacing=self.pacing, period_s=self.T, controller=self.controller.name)
        try:
            if self.pacing == "clock":
                self._run_clock(max_cycles, max_time)
            else:
                self._run_replies(max_cycles, max_time)
        except BaseException as exc:
            self.log.error("loop_aborted", error=f"{type(exc).__name__}: {exc}", state=self.state.name)
            raise
        finally:
            unfreeze_gc(rt.gc_freeze)
            self.running = False
            self.final_frames()
            self._fail_pending()
            self.log.info("loop_stopped", cycles=self.stats.cycles, state=self.state.name)

    def _step(self, k: int, late: float, max_cycles: int | None, max_time: float | None) -> bool:
        """Run cycle k (with its wake lateness), record its timing; True once a run bound is reached."""
        t0 = time.perf_counter()
        self.k = k
        self.t = k * self.T
        self.lateness = late
        self.cycle(self.clock())
        self.compute = time.perf_counter() - t0
        self.stats.record(late, self.compute)
        if self.on_cycle is not None:
            self.on_cycle(self)
        return (max_cycles is not None and self.stats.cycles >= max_cycles) or (
            max_time is not None and self.t >= max_time
        )

    def _run_clock(self, max_cycles: int | None, max_time: float | None) -> None:
        timer = self.timer
        timer.start()
        self.loop_span = (time.monotonic(), math.nan)
        while not self._stop_loop.is_set():
            k, late = timer.wait()
            if self._step(k, late, max_cycles, max_time):
                break
        self.loop_span = (self.loop_span[0], time.monotonic())

    def _run_replies(self, max_cycles: int | None, max_time: float | None) -> None:
        """Cycle k+1 starts once every joint has answered cycle k (or after ``replies_timeout_s``); time
        advances exactly T per cycle; with ``throttle``, never ahead of the wall clock."""
        timeout = self.cfg.timing.replies_timeout_s
        throttle = self.cfg.timing.throttle
        wall0 = self.clock()
        k = 0
        while not self._stop_loop.is_set():
            deadline = self.clock() + timeout
            while not self.feedback.all_fresh and not self._stop_loop.is_set():
                remaining = deadline - self.clock()
                if remaining <= 0:
                    break
                if self.bus.wait(min(remaining, 0.05)) is not None:
                    self._take(self.clock())
            if throttle:
                ahead = wall0 + k * self.T - self.clock()
                if ahead > 0:
                    time.sleep(ahead)
            if self._step(k, 0.0, max_cycles, max_time):
                break
            k += 1

    def final_frames(self) -> None:
        """On the way out: if the motors may still be enabled, zero torque and exit motor mode, then give
        the frames time to leave (the replies to the exit frames prove they did). Idempotent."""
        if self._exit_done.is_set():
            return
        if self.state in ACTIVE:
            self._set_state(State.IDLE, "loop ended")
            for arb, data in self._zero_and_exit():
                self.bus.send(arb, data)
            self.log.info("final_frames", frames="zero torque then exit motor mode, every joint")
        deadline = self.clock() + 0.02
        while self.clock() < deadline and self.bus.wait(0.005) is not None:
            pass
        self._exit_done.set()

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

    # ------------------------------------------------------------------------------------------------
    # the in-process request API (any thread; ndod's service process uses ``link`` instead)

    def _call(self, kind: str, timeout: float = 2.0, **args: Any) -> Any:
        if not self.running:
            raise RequestError("not_running", "the control loop is not running")
        req = Request(kind, args)
        self.requests.put(req)
        if not req.done.wait(timeout):
            raise RequestError(
                "timeout", f"the control loop did not take the {kind} request within {timeout:g} s"
            )
        if req.error is not None:
            raise req.error
        return req.result

    def enable(self) -> Any:
        return self._call("enable")

    def disable(self) -> Any:
        return self._call("disable")

    def estop(self) -> Any:
        return self._call("estop")

    def reset(self) -> Any:
        return self._call("reset")

    def stop_motion(self) -> Any:
        return self._call("stop")

    def shutdown(self, timeout: float = 2.0) -> None:
        """Stop the loop: zero torque, exit motor mode, return once the frames are out."""
        if self.running:
            try:
                self._call("shutdown", timeout=timeout)
            except RequestError:
                self._stop_loop.set()
        else:
            self._stop_loop.set()
        self._exit_done.wait(timeout)

    def request_shutdown(self, why: str = "shutdown") -> None:
        """Non-blocking and reentrant (signal handlers): the loop zeroes torque, exits motor mode, returns."""
        self.requests.put(Request("shutdown", {"why": why}))
        if not self.running:
            self._stop_loop.set()

    def start(self, name: str = "paper") -> Any:
        if self.state != State.HOLD:
            raise RequestError("bad_state", f"start needs HOLD, the daemon is {self.state.name}")
        from_q = self.motion.hold_q
        plan, n = self.store.plan(name, from_q)
        return self._call("start", plan=plan, approach_n=n, name=name, from_q=from_q)

    def add_trajectory(self, tr: Any) -> dict[str, Any]:
        return self.store.add(tr)

    def load(self, path: str | Path, name: str | None = None) -> dict[str, Any]:
        """In-process convenience: read a waypoint file in the caller's process and store it (ndod itself
        never opens a path a client names: ndoctl reads the file and sends the waypoints)."""
        p = Path(path)
        return self.store.load(name or p.stem, load_waypoints(p))

    def list_trajectories(self) -> list[dict[str, Any]]:
        return self.store.listing()

    def status(self) -> dict[str, Any]:
        fb = self.feedback
        return {
            "state": self.state.name,
            "fault": self.fault_reason,
            "pacing": self.pacing,
            "controller": self.controller.name,
            "k": self.k,
            "t": self.t,
            "trajectory": self.motion.plan_name if self.state in (State.RUNNING, State.STOPPING) else "",
            "hold_q": list(self.motion.hold_q),
            "joints": [
                {
                    "name": j.name,
                    "q": fb.q[i],
                    "qd": fb.qd[i],
                    "tau": self.tau[i],
                    "reply_age_cycles": fb.ages[i] if fb.have[i] else None,
                    "fault": fb.faults[i],
                    "temperature": fb.temperature[i],
                }
                for i, j in enumerate(self.cfg.joints)
            ],
        }

    def stats_summary(self) -> dict[str, Any]:
        c = self.codec.counters
        fc = self.feedback.counters
        return {
            **self.stats.summary(),
            "pacing": self.pacing,
            "achieved_rate_hz": (self.k + 1) / (self.loop_span[1] - self.loop_span[0])
            if self.pacing == "clock" and math.isfinite(self.loop_span[1])
            else None,
            "overruns": self.timer.overruns,
            "skipped_cycles": self.timer.skipped,
            "clamped": {"safety": list(self.safety.counters.clamped), "codec": list(c.clamped)},
            "rejected_frames": dict(c.rejected),
            "motor_fault_replies": list(c.motor_faults),
            "faults": self.safety.counters.faults,
            "feedback": {
                "stale_cycles": self.safety.counters.stale_cycles,
                "stale_replies": fc.stale_replies,
                "truncated_drains": fc.truncated_drains,
                "inconsistent": fc.inconsistent,
            },
            "bus": {
                "sent": self.bus.counters.sent,
                "send_errors": self.bus.counters.send_errors,
                "received": self.bus.counters.received,
                "error_frames": self.bus.counters.error_frames,
            },
        }
