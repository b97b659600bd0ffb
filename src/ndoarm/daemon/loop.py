"""ndod's control loop: the 1 kHz cycle (requests and the state machine: daemon/requests.py; the two
pacings: daemon/pacing.py; the in-process API: daemon/api.py; the service process reaches the same
requests through daemon/link.py).

The loop owns the bus, the controller and the state; nothing else runs on its interpreter in ndod (the
control socket, trajectory building and recording streams live in the service process). Requests come
through ``requests`` (polled once per cycle; an e-stop is taken before anything else waiting).

One cycle (``cycle``): read -> request -> reference -> control -> limit -> write -> record.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any, NamedTuple

from ndoarm.bus import BUS_FAULT_STATES
from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.control.model import Vec3
from ndoarm.daemon.api import RequestApi
from ndoarm.daemon.calibrate import HomingDesk
from ndoarm.daemon.config import DaemonConfig
from ndoarm.daemon.contact import on_contact
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.feedback import JointFeedback
from ndoarm.daemon.homing import HomingError
from ndoarm.daemon.machine import Event, Machine, RefusedError
from ndoarm.daemon.motion import ZERO3, Motion
from ndoarm.daemon.pacing import Pacing
from ndoarm.daemon.plans import TrajectoryStore
from ndoarm.daemon.requests import RequestDesk
from ndoarm.daemon.safety import ACTIVE, TRACKING, Safety, State
from ndoarm.daemon.stream_requests import StreamDesk
from ndoarm.daemon.timing import LoopStats, PeriodicTimer
from ndoarm.daemon.tuning import GainDesk
from ndoarm.motor import Codec, JointReply
from ndoarm.motor.joints import reply_lsb
from ndoarm.telemetry import Ring
from ndoarm.trajectory import Sinusoid, sample_sinusoid
from ndoarm.trajectory.envelope import Envelope
from ndoarm.trajectory.governor import Governor

Frame = tuple[int, bytes, bool, bool, float]  # (arbitration id, data, extended, remote, bus timestamp)


class Decision(NamedTuple):
    """What the core decided this cycle, for the shell to carry out (a NamedTuple: built in half the time)."""

    frames: list[tuple[int, bytes]]
    purge: bool  # drop the receive queue before sending (an e-stop: stale replies must not pass as fresh)
    row: tuple[float, ...]  # the telemetry row


HOMING, STREAMING = State.HOMING, State.STREAMING  # (a module's name is read faster than an Enum's)
_new_state = _new_decision = tuple.__new__  # ArmState(...), Decision(...) without their generated __new__
EXIT_REPEAT_CYCLES = 100  # in IDLE / FAULT, re-send "exit motor mode" this often (a lost frame is retried)


class Daemon(RequestApi, Pacing):
    """The loop: its collaborators (feedback, motion and the governor, controller, safety, codec and
    bus, ring), the state machine, the desks that own requests, homing, streaming and gains, and the
    cycle. Its bases are its two faces: the in-process API (daemon/api.py) and the pacing of the cycle
    (daemon/pacing.py)."""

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
        stored_calibration: list[dict[str, Any]] | None = None,
    ) -> None:
        self.cfg = cfg
        self.bus = bus
        self.bus_state: str = getattr(bus, "state", "error-active")  # as the shell last read it
        self.purge = False  # the core asks the shell to drop the receive queue (e-stop)
        self.codec = codec
        self.log = log
        self.pacing = pacing or cfg.timing.pacing
        self.clock = clock
        self.T = cfg.controller.period
        self.controller = make_controller(cfg.controller, cfg.arm, reply_lsb=reply_lsb(cfg.joints))
        self.safety = Safety(cfg.safety, self.T)
        self.feedback = JointFeedback(cfg.safety, self.T)
        self.homing = HomingDesk(self, stored_calibration)  # the calibration and the homing run
        self.streams = StreamDesk(self)  # the stream of STREAMING
        self.gains_desk = GainDesk(self)
        self.motion = Motion(self.T)
        self.governor = Governor(Envelope.of(cfg.safety, self.T))
        self.store = TrajectoryStore(
            cfg.safety, cfg.arm.scaled(cfg.controller.hbar), self.T, end=cfg.trajectories.end
        )
        self.machine = Machine(log)  # the state, changed only through its table (daemon/machine.py)
        self.fault_reason, self.fault_k = "", -1  # the last FAULT's reason and cycle
        self.k, self.t = 0, 0.0
        self.tau: Vec3 = ZERO3
        self.requests_desk = RequestDesk(self)
        self.requests = self.requests_desk.queue  # callers put their Request here
        self.link: Any = None  # the service process's pipes (ndod), pumped once per cycle
        self.ring = ring or Ring(cfg.ring_size)
        self.stats = LoopStats()
        self.timer = PeriodicTimer(self.T, cfg.timing.spin_s)
        self.running = False
        self._stop_loop, self._exit_done = threading.Event(), threading.Event()
        self._truncated = False
        self.lateness = self.compute = self.arm = 0.0  # s; arm: an embedded arm's, apart
        self.loop_span = (math.nan, math.nan)  # monotonic start and end of the clock-paced loop
        self.on_cycle: Callable[[Daemon], None] | None = None  # e.g. the systemd watchdog
        self.exit_code = 0
        self.warm: tuple[int, ...] = ()  # joints at or above their warning temperature
        self.granted: dict[str, Any] = {}  # the RT set-up: asked, granted, missing (daemon/realtime.py)
        self.store.add(sample_sinusoid("paper", Sinusoid(), cfg.trajectories.paper_duration_s, self.T))

    state = property(lambda self: self.machine.state)  # and below, the desks' state (status, tests)
    cal = property(lambda self: self.homing.cal)
    seek = property(lambda self: self.homing.seek)
    seek_queue = property(lambda self: self.homing.seek_queue)
    stream = property(lambda self: self.streams.stream)

    # joint feedback, as the hooks and tests read it
    q = property(lambda self: self.feedback.q)
    qd = property(lambda self: self.feedback.qd)
    have = property(lambda self: self.feedback.have)
    ages = property(lambda self: self.feedback.ages)
    plan_name = property(lambda self: self.motion.plan_name)
    hold_q = property(lambda self: self.motion.hold_q)

    # ------------------------------------------------------------------------------------------------
    # read

    def _drain(self) -> list[Frame]:
        """The shell's read: every frame received so far (up to the drain's budget). Error frames go to
        the bus's own health tracking here; every other frame becomes a value with its bus timestamp."""
        out: list[Frame] = []
        bus = self.bus
        add, stamp = out.append, bus.stamp
        for msg in bus.drain():
            if msg.is_error_frame:
                changed = bus.on_error_frame(msg)
                if changed is not None:
                    self.log.warning("bus_state", state=changed, channel=self.cfg.bus.channel, k=self.k)
                continue
            add((msg.arbitration_id, bytes(msg.data), msg.is_extended_id, msg.is_remote_frame, stamp(msg)))
        self._truncated = self._truncated or bus.truncated
        return out

    def _take(self, wall: float) -> None:  # the shell's read (also while replies pacing waits)
        self.receive(self._drain(), wall)

    def receive(self, frames: list[Frame], wall: float) -> None:
        """Core: frames as values -> the feedback (a Rejected frame is counted by the codec, not used)."""
        decode, on_reply = self.codec.decode, self.feedback.on_reply
        for arb, data, ext, rtr, stamp in frames:
            r = decode(arb, data, ext, rtr)  # (positional: the faster call)
            if isinstance(r, JointReply):
                on_reply(r, stamp, wall)

    def _end_read(self, truncated: bool) -> None:
        self.feedback.end_read(self.k, truncated)
        self.motion.measured(self.feedback.answered)  # each reply's instant's reference: q_ref_meas
        self.homing.power_fault = self.homing.check_power_cycles()
        temps, w = self.feedback.temperature, self.safety.cfg.temperature_warning_c
        if not (self.warm or temps[0] >= w[0] or temps[1] >= w[1] or temps[2] >= w[2]):
            return  # the usual cycle: nothing warm
        warm = self.safety.temperature_warnings(temps)
        if warm != self.warm:  # logged when it changes, not every cycle
            self.warm = warm
            temps = [self.feedback.temperature[i] for i in warm]
            self.log.warning("temperature_warning", joints=list(warm), temperature_c=temps, k=self.k)

    # ------------------------------------------------------------------------------------------------
    # reference, control and limits

    def _reference(self, bounded: list[bool]) -> RefSample:
        """This cycle's reference: the active source's proposal (the guided homing move, the stream, or
        the motion: held pose, plan, stop) through the governor, the only way to the controller
        (trajectory/envelope.py): inside the limits with the stopping distance, within the velocity,
        acceleration and jerk limits, whatever the source proposes."""
        event = ""
        state = self.machine.state  # (the property's read, on the hot path)
        if state == HOMING:
            prop = self.homing.reference()
        elif state == STREAMING:
            prop = self.streams.reference()
        else:
            prop, event = self.motion.reference(self.k)
        ref = self.governor.step(prop, bounded)
        self.motion.governed(self.k, ref)
        if event and state in (State.RUNNING, State.STOPPING):
            self.motion.hold_q = ref.q  # where the reference is (the source's end, unless braked short)
            self.go(Event.FINISHED if self.state == State.RUNNING else Event.STOPPED, event)
        return ref

    def _control(self, ref: RefSample, homed: list[bool], wall: float) -> list[tuple[int, bytes]]:
        """Torque from feedback the loop can vouch for, limited; else zero torque, or a FAULT."""
        fb, sf = self.feedback, self.safety
        q, qd = (fb.q[0], fb.q[1], fb.q[2]), (fb.qd[0], fb.qd[1], fb.qd[2])  # position(), velocity()
        wall_ages = [wall - x for x in fb.wall_last] if self.pacing == "clock" else None
        why = self.homing.power_fault or sf.check_feedback(
            q, qd, fb.ages, wall_ages, fb.faults, fb.enabled, True, fb.temperature, homed
        )
        why = why or fb.inconsistency
        if why is None and self.bus_state in BUS_FAULT_STATES:
            why = f"bus_error: the bus went {self.bus_state} ({self.cfg.bus.channel})"
        c, state = self.controller, _new_state(ArmState, (q, qd))
        if why is None and not (fb.fresh[0] and fb.fresh[1] and fb.fresh[2]):  # a reply missing or old:
            state = c.predicted(state, fb.fresh, max(fb.ages))  # the model's, within predict_missing (8n)
            if state is None:  # else zero torque
                sf.counters.stale_cycles += 1
                c.skip(ref)  # the observer starts a new interval, the zero is remembered
                return self._torque_frames(ZERO3)
            sf.counters.predicted_cycles += 1
        if why is None:
            tau = c.step(state, ref)
            reacted = on_contact(self) if c.last_contact or c.last_adaptations else None  # (rare: no call)
            why = reacted or sf.check_command(q, ref.q, tau, self.machine.state in TRACKING)
            if why is None:
                tau = sf.clamp(tau)
                why = sf.check_saturation()
            if why is None and self.machine.state == HOMING:
                try:
                    tau = self.homing.cap(q, qd, tau)
                except HomingError as exc:
                    why = f"homing_failed: {exc}"
        if why is not None:
            return self.fault(why)
        return self._torque_frames(tau)

    def _torque_frames(self, tau: Vec3) -> list[tuple[int, bytes]]:
        self.tau, enc = tau, self.codec.encode_torque
        return [enc(0, tau[0]), enc(1, tau[1]), enc(2, tau[2])]

    def _idle_frames(self) -> list[tuple[int, bytes]]:
        """IDLE / FAULT: the motors are disabled; a zero-torque frame is ignored by them but answered, which
        is how their state is read (and is safe if one were still enabled)."""
        if self.k % EXIT_REPEAT_CYCLES == 0 and self.state == State.FAULT:
            self.tau = ZERO3
            return [self.codec.special(i, "exit") for i in range(3)]
        return self._torque_frames(ZERO3)

    def go(self, event: Event, why: str = "") -> None:
        """A state change, through the one table (daemon/machine.py)."""
        self.machine.fire(event, why, self.k)

    def guard(self, event: Event) -> None:
        """The table's guard for a request: RequestError bad_state naming what it needs."""
        try:
            self.machine.check(event)
        except RefusedError as exc:
            raise RequestError("bad_state", str(exc)) from None

    def hold_here(self, q: Vec3) -> None:
        """Enabling (HOLD or HOMING): held pose, governor, saturation timers, controller start at q."""
        self.motion.hold(q, self.k)
        self.governor.reset(q)
        self.safety.reset_saturation()
        self.controller.reset(ArmState(q, self.feedback.velocity()))

    def end_sources(self) -> None:
        """Disabled or faulted: no plan, stop, guided move or stream goes on."""
        self.motion.clear()
        self.homing.seek = self.streams.stream = None

    def fault(self, reason: str) -> list[tuple[int, bytes]]:
        self.fault_reason, self.fault_k = reason, self.k
        self.safety.counters.faults += 1
        self.end_sources()
        self.go(Event.FAULT, reason)
        fb = self.feedback
        self.log.error("fault", reason=reason, k=self.k, q=list(fb.q), ages=list(fb.ages))
        return self.zero_and_exit()

    def zero_and_exit(self) -> list[tuple[int, bytes]]:
        """Zero torque at once, then exit motor mode (the order matters: a motor that misses the exit frame
        still holds zero torque)."""
        self.tau = ZERO3
        return [self.codec.encode_torque(i, 0.0) for i in range(3)] + [
            self.codec.special(i, "exit") for i in range(3)
        ]

    # ------------------------------------------------------------------------------------------------
    # write and record

    def _write(self, frames: list[tuple[int, bytes]]) -> None:
        at = self.timer.instant(self.k) if self.pacing == "clock" else self.k  # the commands' instant
        self.feedback.commanded(self.bus.now(), at)
        send = self.bus.send
        for arb, data in frames:
            send(arb, data)

    def _row(self) -> tuple[float, ...]:
        """This cycle's telemetry row (telemetry.COLUMNS; q_ref_meas: the reference at q's instant)."""
        fb, c, m = self.feedback, self.controller, self.motion
        return (
            self.k,
            self.t,
            int(self.machine.state),
            self.lateness * 1e6,
            self.compute * 1e6,
            *fb.q,
            *fb.qd,
            *m.ref.q,
            *m.ref.qd,
            *self.tau,
            *c.last_dhat,
            *c.last_s,
            *m.ref_meas_q,
        )

    # ------------------------------------------------------------------------------------------------
    # the cycle

    def cycle(self, wall: float) -> None:
        """One control cycle. The shell reads the bus (frames to the core) and pumps the service link;
        the core decides; the shell purges the receive queue if told to, writes the frames and records
        the row."""
        self._take(wall)
        truncated, self._truncated = self._truncated, False
        if self.link is not None:
            self.link.pump(self)
        dec = self.decide(truncated, self.bus.state, wall)
        if dec.purge:
            self.bus.purge()
        self._write(dec.frames)
        self.ring.push(dec.row)

    def decide(self, truncated: bool, bus_state: str, wall: float) -> Decision:
        """The core, with no IO: the feedback received so far, whether the drain hit its budget, the bus
        state and the wall time -> the frames to send (read, request, reference, control, limit) and
        the telemetry row. The bus, the link and the ring are the shell's."""
        self.bus_state = bus_state
        self.purge = False
        self._end_read(truncated)
        rd = self.requests_desk
        frames = rd.poll() if rd.pending or not rd.queue.empty() else None  # (most cycles: no request)
        if frames is None and self.machine.state in ACTIVE:
            homed = self.homing.limits_apply()  # whose position limits apply this cycle (once)
            frames = self._control(self._reference(homed), homed, wall)
        elif frames is None:
            frames = self._idle_frames()
        return _new_decision(Decision, (frames, self.purge, self._row()))
