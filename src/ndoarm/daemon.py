"""ndod's core: the 1 kHz cycle, its two pacing modes, the state machine and the in-process service API
(the control socket calls the same methods).

Threads: the RT loop (``run``) owns the bus, the controller and the state; other threads talk to it only
through ``requests`` (a queue the loop polls once per cycle; each request carries an event the caller
waits on) and read the telemetry ring and counters. Heavy work (building a trajectory plan) happens in
the caller's thread; the loop only swaps a finished plan in.

One cycle (``cycle``): read (drain replies, update joint states and ages), take one request, sample the
reference, control (controller.step), limit (safety checks and clamp), write (encode and send), record.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import can

from ndoarm.config import (
    ConfigError,
    ControllerConfig,
    check_keys,
    load_yaml,
    number,
    parse_arm,
    parse_controller,
    parse_hbar,
    resolve_config,
    section,
)
from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.control.observer import eigenvalue_range
from ndoarm.model import ArmParams, Vec3
from ndoarm.protocol import Codec, JointMap, JointReply, check_bus_load, parse_joints
from ndoarm.safety import ACTIVE, Safety, SafetyConfig, State, parse_safety
from ndoarm.sim.config import BusConfig, SimConfig, parse_bus, parse_sim
from ndoarm.telemetry import Recorder, Ring
from ndoarm.timing import (
    LoopStats,
    PeriodicTimer,
    TimingConfig,
    freeze_gc,
    parse_timing,
    setup_realtime,
    unfreeze_gc,
)
from ndoarm.trajectory import (
    Sampled,
    Sinusoid,
    TrajectoryError,
    eval_quintic,
    load_waypoints,
    quintic,
    sample_sinusoid,
    sample_waypoints,
    validate,
    with_approach,
)

NAN3: Vec3 = (math.nan, math.nan, math.nan)
ZERO3: Vec3 = (0.0, 0.0, 0.0)
EXIT_REPEAT_CYCLES = 100  # in IDLE / FAULT, re-send "exit motor mode" this often (a lost frame is retried)


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    path: Path
    arm: ArmParams
    controller: ControllerConfig
    joints: tuple[JointMap, JointMap, JointMap]
    bus: BusConfig
    timing: TimingConfig
    safety: SafetyConfig
    ring_size: int
    paper_duration: float
    sim: SimConfig | None  # the embedded simulated arm (configs/sim.yaml), None on a real bus
    observer_eigenvalues: tuple[float, float, float]


def load_config(name_or_path: str | Path) -> DaemonConfig:
    path = resolve_config(str(name_or_path))
    d = load_yaml(path)
    hbar = parse_hbar(d.get("model_error"))
    ctrl = parse_controller(d.get("controller"), hbar=hbar)
    arm = parse_arm(d.get("arm"))
    joints = parse_joints(d.get("joints"))
    bus = parse_bus(d.get("bus"))
    check_bus_load(joints, ctrl.rate_hz, bus.bitrate)
    peak = (joints[0].motor.peak_torque, joints[1].motor.peak_torque, joints[2].motor.peak_torque)
    # the motor's peak torque is on its output; the joint sees it through the gear ratio
    peak = tuple(p * j.gear_ratio for p, j in zip(peak, joints, strict=True))
    safety = parse_safety(d.get("safety"), peak)  # type: ignore[arg-type]
    ctrl = replace(
        ctrl,
        torque_limit=tuple(min(a, b) for a, b in zip(ctrl.torque_limit, safety.torque_limit, strict=True)),
    )
    tel = section(d.get("telemetry"), "telemetry", required=False)
    check_keys(tel, "telemetry", {"ring_size"})
    ring = tel.get("ring_size", 1 << 16)
    if isinstance(ring, bool) or not isinstance(ring, int) or not 1000 <= ring <= 1 << 22:
        raise ConfigError("telemetry.ring_size", f"expected an integer 1000..4194304, got {ring!r}")
    tr = section(d.get("trajectories"), "trajectories", required=False)
    check_keys(tr, "trajectories", {"paper_duration_s"})
    sim_d = d.get("sim")
    embedded = isinstance(sim_d, dict) and bool(sim_d.get("embedded"))
    sim = parse_sim(sim_d) if embedded else None
    if isinstance(sim_d, dict) and not isinstance(sim_d.get("embedded", False), bool):
        raise ConfigError("sim.embedded", f"expected true or false, got {sim_d['embedded']!r}")
    ev = eigenvalue_range(arm.scaled(hbar), ctrl.observer.gain, ctrl.observer.structure, n=100)
    return DaemonConfig(
        path=path,
        arm=arm,
        controller=ctrl,
        joints=joints,
        bus=bus,
        timing=parse_timing(d.get("timing")),
        safety=safety,
        ring_size=ring,
        paper_duration=number(tr, "paper_duration_s", "trajectories", 10.0, lo=0.1, hi=3600.0),
        sim=sim,
        observer_eigenvalues=ev,
    )


class RequestError(Exception):
    """A request the daemon refuses; ``code`` is a short machine-readable reason."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


class _Request:
    __slots__ = ("args", "done", "error", "kind", "result")

    def __init__(self, kind: str, args: dict[str, Any]) -> None:
        self.kind = kind
        self.args = args
        self.done = threading.Event()
        self.result: Any = None
        self.error: RequestError | None = None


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
    ) -> None:
        self.cfg = cfg
        self.bus = bus
        self.codec = codec
        self.log = log
        self.pacing = pacing or cfg.timing.pacing
        self.clock = clock
        self.T = cfg.controller.period
        self.controller = make_controller(cfg.controller, cfg.arm)
        self.nominal = cfg.arm.scaled(cfg.controller.hbar)
        self.safety = Safety(cfg.safety)
        self.state = State.IDLE
        self.fault_reason = ""
        self.k = 0
        self.t = 0.0
        # joint feedback (latest reply per joint)
        self.q: list[float] = list(NAN3)
        self.qd: list[float] = list(NAN3)
        self.ages = [1 << 30, 1 << 30, 1 << 30]
        self.fresh = [False, False, False]
        self.have = [False, False, False]
        self.wall_last = [-math.inf, -math.inf, -math.inf]
        self.faults = [0, 0, 0]
        self.enabled: list[bool | None] = [None, None, None]
        self.temperature = list(NAN3)
        # reference
        self.hold_q: Vec3 = NAN3
        self.plan: Sampled | None = None
        self.plan_name = ""
        self.plan_k0 = 0
        self.approach_n = 0
        self.stop: tuple[tuple[float, ...], ...] | None = None
        self.stop_k0 = 0
        self.stop_n = 0
        self.ref: RefSample = RefSample(NAN3, ZERO3, ZERO3)
        self.tau: Vec3 = ZERO3
        self.trajectories: dict[str, Sampled] = {}
        self.requests: queue.SimpleQueue[_Request] = queue.SimpleQueue()
        self.ring = Ring(cfg.ring_size)
        self.recorder = Recorder(self.ring)
        self.stats = LoopStats()
        self.timer = PeriodicTimer(self.T, cfg.timing.spin_s)
        self.running = False
        self._stop_loop = threading.Event()
        self._exit_done = threading.Event()
        self.lateness = 0.0
        self.compute = 0.0
        self.loop_span = (math.nan, math.nan)  # monotonic start and end of the clock-paced loop
        self.on_cycle: Callable[[Daemon], None] | None = None  # e.g. the systemd watchdog (ipc issue)
        self.add_trajectory(sample_sinusoid("paper", Sinusoid(), cfg.paper_duration, self.T))

    # ------------------------------------------------------------------------------------------------
    # read

    def _on_frame(self, msg: can.Message, wall: float) -> None:
        if msg.is_error_frame:
            self.bus.counters.error_frames += 1
            return
        r = self.codec.decode(
            msg.arbitration_id, bytes(msg.data), is_extended=msg.is_extended_id, is_remote=msg.is_remote_frame
        )
        if not isinstance(r, JointReply):
            return  # Rejected: counted by the codec, never trusted
        i = r.joint
        self.q[i] = r.position
        self.qd[i] = r.velocity
        self.faults[i] = r.fault
        self.enabled[i] = r.enabled
        self.temperature[i] = r.temperature
        self.fresh[i] = True
        self.have[i] = True
        self.wall_last[i] = wall

    def _read(self, wall: float) -> None:
        for msg in self.bus.drain():
            self._on_frame(msg, wall)
        for i in range(3):
            self.ages[i] = 0 if self.fresh[i] else self.ages[i] + 1
            self.fresh[i] = False

    # ------------------------------------------------------------------------------------------------
    # requests (run on the RT thread, one per cycle)

    def _poll_request(self) -> list[tuple[int, bytes]] | None:
        try:
            req = self.requests.get_nowait()
        except queue.Empty:
            return None
        frames: list[tuple[int, bytes]] | None = None
        try:
            frames, req.result = self._handle(req)
        except RequestError as exc:
            req.error = exc
        finally:
            req.done.set()
        return frames

    def _set_state(self, s: State, why: str = "") -> None:
        if s != self.state:
            self.log.info("state", old=self.state.name, new=s.name, why=why, k=self.k)
            self.state = s

    def _handle(self, req: _Request) -> tuple[list[tuple[int, bytes]] | None, Any]:
        kind, a = req.kind, req.args
        s = self.state
        if kind == "estop":
            frames = self._fault("estop: requested by operator")
            self.bus.purge()  # stale replies must not be mistaken for fresh ones
            return frames, {"state": self.state.name}
        if kind == "enable":
            if s != State.IDLE:
                raise RequestError("bad_state", f"enable needs IDLE, the daemon is {s.name}")
            why = self.safety.check_enable(tuple(self.q), self.ages, self.faults, self.have)  # type: ignore[arg-type]
            if why:
                raise RequestError("refused", f"not enabling: {why}")
            q = (self.q[0], self.q[1], self.q[2])
            self.hold_q = q
            self.controller.reset(ArmState(q, (self.qd[0], self.qd[1], self.qd[2])))
            self._set_state(State.HOLD, "enable")
            return [self.codec.special(i, "enter") for i in range(3)], {"state": "HOLD", "hold_q": list(q)}
        if kind == "disable":
            if s not in ACTIVE:
                raise RequestError(
                    "bad_state", f"disable needs HOLD, RUNNING or STOPPING, the daemon is {s.name}"
                )
            self._set_state(State.IDLE, "disable")
            return self._zero_and_exit(), {"state": "IDLE"}
        if kind == "start":
            if s != State.HOLD:
                raise RequestError("bad_state", f"start needs HOLD, the daemon is {s.name}")
            if a["from_q"] != self.hold_q:
                raise RequestError("retry", "the hold position changed while the plan was built; start again")
            self.plan, self.approach_n = a["plan"], a["approach_n"]
            self.plan_name = a["name"]
            self.plan_k0 = self.k
            self._set_state(State.RUNNING, f"start {a['name']}")
            return None, {"state": "RUNNING", "trajectory": a["name"], "approach_s": self.approach_n * self.T}
        if kind == "stop":
            if s != State.RUNNING:
                raise RequestError("bad_state", f"stop needs RUNNING, the daemon is {s.name}")
            self._begin_stop()
            return None, {"state": "STOPPING", "stop_s": self.stop_n * self.T}
        if kind == "reset":
            if s != State.FAULT:
                raise RequestError("bad_state", f"reset clears a FAULT, the daemon is {s.name}")
            self.fault_reason = ""
            self._set_state(State.IDLE, "reset")
            return None, {"state": "IDLE"}
        if kind == "shutdown":
            frames = self._zero_and_exit() if s in ACTIVE else None
            if s in ACTIVE:
                self._set_state(State.IDLE, "shutdown")
            self._stop_loop.set()
            return frames, {"state": self.state.name}
        raise RequestError("unknown_request", f"unknown request {kind!r}")

    def _begin_stop(self) -> None:
        """A quintic from the current reference (q, qd, qdd) to rest, over ``stop_time_s``, ending where
        a constant deceleration would have stopped."""
        Ts = self.cfg.safety.stop_time_s
        r = self.ref
        self.stop = tuple(
            quintic(r.q[j], r.qd[j], r.qdd[j], r.q[j] + 0.5 * r.qd[j] * Ts, 0.0, 0.0, Ts) for j in range(3)
        )
        self.stop_k0 = self.k
        self.stop_n = round(Ts / self.T)
        self._set_state(State.STOPPING, "stop")

    def _fault(self, reason: str) -> list[tuple[int, bytes]]:
        self.fault_reason = reason
        self.safety.counters.faults += 1
        self.plan = None
        self.stop = None
        self._set_state(State.FAULT, reason)
        self.log.error("fault", reason=reason, k=self.k, q=list(self.q), ages=list(self.ages))
        return self._zero_and_exit()

    def _zero_and_exit(self) -> list[tuple[int, bytes]]:
        """Zero torque at once, then exit motor mode (the order matters: a motor that misses the exit frame
        still holds zero torque)."""
        self.tau = ZERO3
        return [self.codec.encode_torque(i, 0.0) for i in range(3)] + [
            self.codec.special(i, "exit") for i in range(3)
        ]

    # ------------------------------------------------------------------------------------------------
    # reference

    def _reference(self) -> RefSample:
        s = self.state
        if s == State.RUNNING and self.plan is not None:
            i = self.k - self.plan_k0
            if i >= self.plan.n - 1:  # finished: hold its last point
                last = self.plan.at(self.plan.n - 1)
                self.hold_q = last.q
                self.plan = None
                self._set_state(State.HOLD, "trajectory finished")
                return RefSample(self.hold_q, ZERO3, ZERO3)
            return self.plan.at(i)
        if s == State.STOPPING and self.stop is not None:
            i = self.k - self.stop_k0
            if i >= self.stop_n:
                t_end = self.stop_n * self.T
                end = [float(eval_quintic(c, t_end)[0]) for c in self.stop]
                self.hold_q = (end[0], end[1], end[2])
                self.stop = None
                self._set_state(State.HOLD, "stopped")
                return RefSample(self.hold_q, ZERO3, ZERO3)
            t = i * self.T
            v = [eval_quintic(c, t) for c in self.stop]
            return RefSample(
                (float(v[0][0]), float(v[1][0]), float(v[2][0])),
                (float(v[0][1]), float(v[1][1]), float(v[2][1])),
                (float(v[0][2]), float(v[1][2]), float(v[2][2])),
            )
        return RefSample(self.hold_q, ZERO3, ZERO3)

    # ------------------------------------------------------------------------------------------------
    # the cycle

    def cycle(self, wall: float) -> None:
        """One control cycle: read, (request), reference, control, limit, write, record."""
        self._read(wall)
        frames = self._poll_request()
        if frames is None:
            self.ref = ref = self._reference()
            if self.state in ACTIVE:
                q = (self.q[0], self.q[1], self.q[2])
                qd = (self.qd[0], self.qd[1], self.qd[2])
                wall_ages = None
                if self.pacing == "clock":
                    wall_ages = [wall - x for x in self.wall_last]
                why = self.safety.check_feedback(q, qd, self.ages, wall_ages, self.faults, self.enabled, True)
                tau = ZERO3
                if why is None:
                    tau = self.controller.step(ArmState(q, qd), ref)
                    why = self.safety.check_command(
                        q, ref.q, tau, self.state in (State.RUNNING, State.STOPPING)
                    )
                if why is not None:
                    frames = self._fault(why)
                else:
                    self.tau = tau = self.safety.clamp(tau)
                    enc = self.codec.encode_torque
                    frames = [enc(0, tau[0]), enc(1, tau[1]), enc(2, tau[2])]
            else:
                # IDLE / FAULT: the motors are disabled; a zero-torque frame is ignored by them but
                # answered, which is how their state is read (and is safe if one were still enabled)
                self.tau = ZERO3
                if self.k % EXIT_REPEAT_CYCLES == 0 and self.state == State.FAULT:
                    frames = [self.codec.special(i, "exit") for i in range(3)]
                else:
                    frames = [self.codec.encode_torque(i, 0.0) for i in range(3)]
        send = self.bus.send
        for arb, data in frames:
            send(arb, data)
        c = self.controller
        self.ring.push(
            (
                self.k,
                self.t,
                int(self.state),
                self.lateness * 1e6,
                self.compute * 1e6,
                *self.q,
                *self.qd,
                *self.ref.q,
                *self.ref.qd,
                *self.tau,
                *c.last_dhat,
                *c.last_s,
            )
        )

    # ------------------------------------------------------------------------------------------------
    # the loops

    def run(self, max_cycles: int | None = None, max_time: float | None = None) -> None:
        """The RT loop, in the calling thread, until ``shutdown`` (or the given bounds)."""
        rt = self.cfg.timing.rt
        setup_realtime(rt, self.log)
        self.running = True
        flusher = threading.Thread(target=self._service_loop, name="ndod-service", daemon=True)
        flusher.start()
        freeze_gc(rt.gc_freeze)
        self.log.info("loop_started", pacing=self.pacing, period_s=self.T, controller=self.controller.name)
        try:
            if self.pacing == "clock":
                self._run_clock(max_cycles, max_time)
            else:
                self._run_replies(max_cycles, max_time)
        finally:
            unfreeze_gc(rt.gc_freeze)
            self.running = False
            self._final_frames()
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
            while not all(self.fresh) and not self._stop_loop.is_set():
                remaining = deadline - self.clock()
                if remaining <= 0:
                    break
                msg = self.bus.wait(min(remaining, 0.05))
                if msg is not None:
                    for m in self.bus.drain():
                        self._on_frame(m, self.clock())
            if throttle:
                ahead = wall0 + k * self.T - self.clock()
                if ahead > 0:
                    time.sleep(ahead)
            if self._step(k, 0.0, max_cycles, max_time):
                break
            k += 1

    def _final_frames(self) -> None:
        """On the way out: if the motors may still be enabled, zero torque and exit motor mode, then give
        the frames time to leave (the replies to the exit frames prove they did)."""
        if self.state in ACTIVE:
            self._set_state(State.IDLE, "loop ended")
            for arb, data in self._zero_and_exit():
                self.bus.send(arb, data)
        deadline = self.clock() + 0.02
        while self.clock() < deadline and self.bus.wait(0.005) is not None:
            pass
        self._exit_done.set()

    def _service_loop(self) -> None:
        """Off the RT thread: stream the telemetry ring to the recording file."""
        while self.running or not self._exit_done.is_set():
            self.recorder.flush()
            if self._exit_done.wait(0.1):
                break
        self.recorder.flush()

    def _fail_pending(self) -> None:
        while True:
            try:
                req = self.requests.get_nowait()
            except queue.Empty:
                return
            req.error = RequestError("not_running", "the control loop has stopped")
            req.done.set()

    # ------------------------------------------------------------------------------------------------
    # the service API (any thread)

    def _call(self, kind: str, timeout: float = 2.0, **args: Any) -> Any:
        if not self.running:
            raise RequestError("not_running", "the control loop is not running")
        req = _Request(kind, args)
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

    def request_shutdown(self) -> None:
        """Non-blocking, for signal handlers: the loop zeroes torque, exits motor mode and returns."""
        self.requests.put(_Request("shutdown", {}))
        if not self.running:
            self._stop_loop.set()

    def start(self, name: str = "paper") -> Any:
        traj = self.trajectories.get(name)
        if traj is None:
            raise RequestError(
                "unknown_trajectory",
                f"no trajectory named {name!r}; loaded: {', '.join(sorted(self.trajectories))}",
            )
        if self.state != State.HOLD:
            raise RequestError("bad_state", f"start needs HOLD, the daemon is {self.state.name}")
        from_q = self.hold_q
        plan, n = with_approach(traj, from_q, self.cfg.safety)
        try:
            validate(plan, self.cfg.safety, self.nominal)
        except TrajectoryError as exc:
            raise RequestError("invalid_trajectory", f"approach from {list(from_q)}: {exc}") from None
        return self._call("start", plan=plan, approach_n=n, name=name, from_q=from_q)

    def add_trajectory(self, tr: Sampled) -> dict[str, Any]:
        validate(tr, self.cfg.safety, self.nominal)
        self.trajectories = {**self.trajectories, tr.name: tr}  # a new dict: the running plan is untouched
        return {"name": tr.name, "duration_s": tr.duration, "samples": tr.n}

    def load(self, path: str | Path, name: str | None = None) -> dict[str, Any]:
        """Read, interpolate, pre-sample and validate a waypoint file; store it under ``name`` (default:
        the file's stem). Raises TrajectoryError naming the row / time and joint."""
        p = Path(path)
        nm = name or p.stem
        if not nm.replace("-", "_").isidentifier():
            raise TrajectoryError(f"trajectory name {nm!r}: use letters, digits, - and _")
        return self.add_trajectory(sample_waypoints(nm, load_waypoints(p), self.T))

    def list_trajectories(self) -> list[dict[str, Any]]:
        return [
            {"name": t.name, "duration_s": t.duration, "samples": t.n} for t in self.trajectories.values()
        ]

    def status(self) -> dict[str, Any]:
        return {
            "state": self.state.name,
            "fault": self.fault_reason,
            "pacing": self.pacing,
            "controller": self.controller.name,
            "k": self.k,
            "t": self.t,
            "trajectory": self.plan_name if self.state in (State.RUNNING, State.STOPPING) else "",
            "joints": [
                {
                    "name": j.name,
                    "q": self.q[i],
                    "qd": self.qd[i],
                    "tau": self.tau[i],
                    "reply_age_cycles": self.ages[i] if self.have[i] else None,
                    "fault": self.faults[i],
                    "temperature": self.temperature[i],
                }
                for i, j in enumerate(self.cfg.joints)
            ],
            "recording": str(self.recorder.path) if self.recorder.active else "",
        }

    def stats_summary(self) -> dict[str, Any]:
        c = self.codec.counters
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
            "bus": {
                "sent": self.bus.counters.sent,
                "send_errors": self.bus.counters.send_errors,
                "received": self.bus.counters.received,
                "error_frames": self.bus.counters.error_frames,
            },
        }

    def record_start(self, path: str | Path) -> dict[str, Any]:
        return {"path": str(self.recorder.start(path))}

    def record_stop(self) -> dict[str, Any]:
        return self.recorder.stop()
