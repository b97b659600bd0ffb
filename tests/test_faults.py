"""Fault injection, in process (issue 10, items 1-3): ndod's loop in clock pacing against a simulated arm
that answers inside the daemon's send(), as hardware does (so machine load cannot make a reply late), and
a third bus instance that sees every frame. Each test was first run against the code before the fix and
failed there (docs/safety.md lists what each one shows)."""

from __future__ import annotations

import itertools
import math
import signal
import threading
from dataclasses import replace

import can
import pytest

from ndoarm.bus import Bus
from ndoarm.daemon import Daemon, load_config
from ndoarm.daemon.feedback import MOTION_WINDOW
from ndoarm.daemon.safety import State
from ndoarm.logs import setup as setup_logs
from ndoarm.motor import EXIT_MOTOR_MODE, JointReply
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.sim.config import SimConfig
from ndoarm.sim.server import SimArm

from .support import CONFIGS, Spy, exited, until

PLATFORM = CONFIGS / "platform.yaml"
REPLY_IDS = {0x11, 0x12, 0x13}
LOG = setup_logs("warning", json=True)
_chan = itertools.count()


class ClockRig:
    """The daemon's bus answers through the simulated arm inside send(); every controller step is checked
    against the newest reply the arm has sent (the answer to the previous cycle's command)."""

    def __init__(self, sim: SimConfig | None = None, safety: dict | None = None) -> None:
        chan = f"faults{next(_chan)}"
        cfg = load_config(PLATFORM)
        cfg = replace(cfg, timing=replace(cfg.timing, pacing="clock"))
        # a hypervisor freeze here can stall the loop past the 0.1 s wall-clock reply age (tested on its
        # own in test_safety.py): allow 1 s so that these tests judge what they inject, not the machine
        cfg = replace(cfg, safety=replace(cfg.safety, max_reply_age_s=1.0, **(safety or {})))
        self.cfg = cfg
        self.codec = codec_for_config(PLATFORM, cfg.joints)
        self.arm_bus = can.Bus(interface="virtual", channel=chan)
        self.spy_bus = can.Bus(interface="virtual", channel=chan)
        self.spy = Spy(self.spy_bus)
        self.sim = SimArm(
            cfg.arm,
            cfg.joints,
            self.codec,
            sim or SimConfig(pace="lockstep", q0=(0.0, 0.0, 0.0)),
            self.arm_bus,
        )
        self.bus = Bus.open("virtual", chan)
        self.bus.only(REPLY_IDS)  # as ndod does
        self.replied: list[float | None] = [None, None, None]  # the newest reply's position per joint
        self.before_reply = None  # hook(i) -> frames to put on the bus just before joint i's reply
        real_send, sim_send = self.bus.send, self.sim._send
        # the arm's side decodes its own replies with the codec as it is now: a test that patches the
        # daemon's codec.decode (_poison) must not also change, or count, what the arm's thread decodes
        arm_decode = self.codec.decode

        def send(arb: int, data: bytes) -> bool:
            ok = real_send(arb, data)
            self.sim.pump(0.0)
            return ok

        def arm_send(arb: int, data: bytes) -> None:
            r = arm_decode(arb, data)
            if isinstance(r, JointReply):
                if self.before_reply is not None:
                    for m in self.before_reply(r.joint):
                        self.arm_bus.send(m)
                self.replied[r.joint] = r.position
            sim_send(arb, data)

        self.bus.send = send  # type: ignore[method-assign]
        self.sim._send = arm_send  # type: ignore[method-assign]
        self.daemon = Daemon(cfg, self.bus, self.codec, LOG, pacing="clock")
        self.steps = 0
        self.max_qd = [0.0, 0.0, 0.0]
        self.stale_steps: list[tuple[int, tuple, list]] = []
        real_step = self.daemon.controller.step

        def step(state, ref):
            self.steps += 1
            self.max_qd = [max(a, abs(b)) for a, b in zip(self.max_qd, state.qd, strict=True)]
            used = list(state.q)  # both decoded from the reply's bytes: equal when it is the same reply
            newest = list(self.replied)
            if used != newest:
                self.stale_steps.append((self.daemon.k, tuple(state.q), list(self.replied)))
            return real_step(state, ref)

        self.daemon.controller.step = step  # type: ignore[method-assign]
        self.loop = threading.Thread(target=self.daemon.run, daemon=True)

    def start(self) -> ClockRig:
        self.loop.start()
        self.wait(lambda d: d.running and all(d.have) and d.k > 20, "first replies")
        return self

    def wait(self, cond, what: str, timeout: float = 60.0) -> None:
        if not until(lambda: cond(self.daemon), timeout):
            raise AssertionError(f"timed out waiting for {what}; status {self.daemon.status()}")

    def cycles(self, n: int) -> None:
        k0 = self.daemon.k
        self.wait(lambda d: d.k >= k0 + n or not d.running, f"{n} cycles")

    def close(self) -> None:
        self.daemon.shutdown()
        self.loop.join(5)
        for b in (self.arm_bus, self.spy_bus):
            b.shutdown()
        self.bus.shutdown()


@pytest.fixture
def clock_rig():
    made: list[ClockRig] = []

    def make(**kw) -> ClockRig:
        r = ClockRig(**kw).start()
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


def _junk(n: int = 1) -> list[can.Message]:
    return [can.Message(arbitration_id=0x7FF, data=b"\x00" * 8, is_extended_id=False) for _ in range(n)]


def _zero_then_exit(r: ClockRig, frames: list[can.Message]) -> None:
    """Every joint got a zero-torque frame, and after it an exit-motor-mode frame."""
    for arb in (1, 2, 3):
        mine = [m for m in frames if m.arbitration_id == arb]
        exits = [i for i, m in enumerate(mine) if bytes(m.data) == EXIT_MOTOR_MODE]
        assert exits, f"no exit frame to motor {arb}"
        before = r.codec.motor.decode_command(arb, bytes(mine[exits[0] - 1].data))
        assert before.kind == "command" and abs(before.t_ff) < 0.005


# --- item 1: replies behind a filtered frame, and a burst of junk ---------------------------------------


def test_a_junk_frame_before_every_reply_never_makes_torque_from_old_feedback(clock_rig):
    r = clock_rig()
    d = r.daemon
    d.enable()
    d.start("paper")
    junk_sent = [0]

    def junk(i: int) -> list[can.Message]:
        junk_sent[0] += 1
        return _junk()

    rejected0 = d.codec.counters.rejected["unknown_id"]
    r.before_reply = junk
    steps0 = r.steps
    # the hook is set and cleared from this thread while the loop may be between two joints' replies, so
    # the count of junk frames is not 3 per step exactly: wait for both the steps and the junk
    r.wait(
        lambda d: (r.steps >= steps0 + 300 and junk_sent[0] >= 900) or d.state != State.RUNNING,
        "300 torques and 900 junk frames",
    )
    r.before_reply = None
    assert d.state == State.RUNNING, d.fault_reason
    assert r.steps >= steps0 + 300
    assert r.stale_steps == [], f"{len(r.stale_steps)} torques from old replies, first {r.stale_steps[0]}"
    r.cycles(5)  # the last junk frames drained
    assert d.codec.counters.rejected["unknown_id"] - rejected0 == junk_sent[0] >= 900  # each counted


def test_a_burst_of_10000_junk_frames_is_counted_and_the_motors_are_read_within_3_cycles(clock_rig):
    r = clock_rig()
    d = r.daemon
    d.enable()
    r.cycles(100)
    ages: list[tuple[int, list[int]]] = []
    d.on_cycle = lambda d: ages.append((d.k, list(d.ages)))
    rx = r.bus.bus.queue  # the daemon's receive queue on the virtual bus: the burst lands there at once
    for m in _junk(10_000):
        rx.put_nowait(m)
    n_burst = len(ages)  # cycles run so far (a drain of thousands of frames overruns: k skips deadlines)
    r.wait(lambda d: len(ages) > n_burst + 6, "6 cycles after the burst")
    n_read = next((n for n, (_, a) in enumerate(ages) if n >= n_burst and a == [0, 0, 0]), None)
    assert n_read is not None and n_read - n_burst < 3, (
        f"read {n_read} cycles after the burst, {ages[n_burst:]}"
    )
    assert d.codec.counters.rejected["unknown_id"] >= 10_000
    assert d.state == State.HOLD, d.fault_reason
    assert r.stale_steps == []


# --- item 2: impossible feedback inside the limits --------------------------------------------------------


def _poison(r: ClockRig, monkeypatch, joint: int, field: str, value_for) -> threading.Event:
    d = r.daemon
    real = d.codec.decode
    hit = threading.Event()

    def poisoned(arb, data, *a, **kw):  # the loop passes the flags positionally
        out = real(arb, data, *a, **kw)
        if isinstance(out, JointReply) and out.joint == joint and d.state in (State.HOLD, State.RUNNING):
            v = value_for(out)
            if v is not None:
                hit.set()
                return out._replace(**{field: v})
        return out

    monkeypatch.setattr(d.codec, "decode", poisoned)
    return hit


def test_a_wrapped_position_in_hold_faults_without_a_torque_from_it(clock_rig, monkeypatch):
    r = clock_rig()
    d = r.daemon
    d.enable()
    r.cycles(50)
    n0 = len(r.spy.frames)
    hit = _poison(r, monkeypatch, 0, "position", lambda rep: -2.95 if d.k > 100 else None)
    r.wait(lambda d: d.state == State.FAULT, "fault")
    assert hit.is_set()
    assert d.fault_reason.startswith("implausible_feedback: joint 0 position"), d.fault_reason
    assert r.stale_steps == []  # no torque was computed from the reading (nor from any other old one)
    _zero_then_exit(r, r.spy.wait_for(exited, "exit motor mode to every joint", n0))


def _enabled(clock_rig, state: str) -> tuple[ClockRig, Daemon]:
    """A rig enabled in HOLD, or RUNNING the paper trajectory, 50 cycles on."""
    r = clock_rig()
    d = r.daemon
    d.enable()
    if state == "RUNNING":
        d.start("paper")
    r.cycles(50)
    return r, d


@pytest.mark.parametrize("state", ["HOLD", "RUNNING"])
def test_a_velocity_reversing_on_every_reply_faults_at_once(clock_rig, monkeypatch, state):
    r, d = _enabled(clock_rig, state)
    sign = itertools.cycle((9.9, -9.9))
    ks: list[float] = []  # the stamp of each of joint 1's replies from now on (the instant its command left)

    def reversing(rep):
        ks.append(d.feedback.sent_k)  # what this read's fresh replies are stamped with
        return next(sign) if len(ks) > 1 else None  # the first as it is: what the second is checked against

    saw: list[float] = []  # the poisoned velocities the controller was given
    rig_step = d.controller.step

    def step(state, ref):
        saw.extend(v for v in state.qd if abs(v) > 9.0)
        return rig_step(state, ref)

    monkeypatch.setattr(d.controller, "step", step)
    hit = _poison(r, monkeypatch, 1, "velocity", reversing)
    r.wait(lambda d: d.state == State.FAULT, "fault")
    assert hit.is_set()
    assert d.fault_reason.startswith("implausible_feedback: joint 1 velocity"), d.fault_reason
    # the first poisoned reply is 9.9 rad/s from its predecessor: refused when their commands left one
    # period apart (5.5 rad/s at most, at the 5000 rad/s^2 bound), but within the bound when the loop
    # skipped a deadline or woke late between the two (2 ms on a loaded machine: 10.5 rad/s; a flake of 3
    # in 10 runs until the test said so; the stamps say it, not the reading cycles). Then the controller
    # is given it once, and the first reversal (19.8 rad/s) is the FAULT. Never more than that one.
    assert len(saw) <= (0 if ks[1] - ks[0] < 1.5 else 1), (saw, ks[:4])


@pytest.mark.parametrize("state", ["HOLD", "RUNNING"])
def test_a_steady_velocity_bias_faults_within_the_motion_window(clock_rig, monkeypatch, state):
    # joint 1's velocity replies drift 3 rad/s high within the per-cycle bound and stay there: every pair
    # of replies is plausible, and the controller would push the arm against a motion it does not make
    r, d = _enabled(clock_rig, state)
    ks: list[int] = []

    def biased(rep):
        ks.append(d.k)
        return rep.velocity + min(3.0, 0.25 * len(ks))

    hit = _poison(r, monkeypatch, 1, "velocity", biased)
    r.wait(lambda d: d.state == State.FAULT, "fault", timeout=10.0)
    assert hit.is_set()
    assert d.fault_reason.startswith("implausible_feedback: joint 1 velocity replies average"), d.fault_reason
    # 2 rad/s of bias past the window's tolerance (1.95 rad/s over 50 ms at the defaults): within two
    # windows, counted as the window is, in joint 1's replies up to the FAULT's cycle (not d.k: the loop
    # goes on in FAULT while this thread wakes, and a deadline the loaded machine skipped sends no
    # command, so the lockstep arm gives no reply for it)
    n = sum(1 for k in ks if k <= d.fault_k)
    assert n <= 2 * MOTION_WINDOW + 1, (n, d.fault_k - ks[0], d.fault_reason)


def test_a_joint_held_at_its_torque_limit_faults(clock_rig):
    # the shoulder held horizontal needs ~0.74 N m: with 0.3 N m it cannot carry the arm and sags
    r = clock_rig(safety={"hold_error_limit": 3.0, "tracking_error_limit": 3.0})
    d = r.daemon
    d.safety.cfg = replace(d.safety.cfg, torque_limit=(18.0, 0.3, 7.0))
    d.enable()
    r.wait(lambda d: d.state == State.FAULT, "fault")
    assert d.fault_reason.startswith("torque_saturated: joint 1"), d.fault_reason


def test_a_pushed_arm_in_hold_faults_on_the_hold_error(clock_rig):
    from ndoarm.sim.config import Disturbance

    sim = SimConfig(
        pace="lockstep", q0=(0.0, 0.0, 0.0), disturbances=(Disturbance("step", 2, 7.5, time=0.5),)
    )
    r = clock_rig(sim=sim, safety={"max_saturated_s": 30.0})
    d = r.daemon
    d.enable()
    r.wait(lambda d: d.state == State.FAULT, "fault")
    assert d.fault_reason.startswith("hold_error: joint 2"), d.fault_reason


# --- item 3: every way out ends with zero torque then exit -------------------------------------------------


def _running(clock_rig) -> tuple[ClockRig, Daemon, int]:
    """A rig 100 cycles into the paper trajectory, and the spy's frame count then."""
    r = clock_rig()
    r.daemon.enable()
    r.daemon.start("paper")
    r.cycles(100)
    return r, r.daemon, len(r.spy.frames)


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT, signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_running_ends_with_zero_then_exit_for_every_joint(clock_rig, sig):
    from ndoarm.daemon.main import install_shutdown_signals

    r, d, n0 = _running(clock_rig)
    old = {s: signal.getsignal(s) for s in (signal.SIGHUP, signal.SIGQUIT, signal.SIGTERM, signal.SIGINT)}
    try:
        install_shutdown_signals(d, LOG)
        signal.raise_signal(sig)
        r.loop.join(10)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    assert not r.loop.is_alive()  # so every frame it sent is in the spy's queue
    after = [m for m in r.spy.frames[n0:] if m.arbitration_id in (1, 2, 3)]
    assert [bytes(m.data) for m in after[-3:]] == [EXIT_MOTOR_MODE] * 3
    _zero_then_exit(r, after)
    assert not any(m.enabled for m in r.sim.motors)


def test_an_exception_escaping_the_loop_ends_with_zero_then_exit(clock_rig, monkeypatch):
    escaped: list[BaseException] = []
    monkeypatch.setattr(threading, "excepthook", lambda a: escaped.append(a.exc_value))
    r, d, n0 = _running(clock_rig)
    real = d.controller.step

    def broken(state, ref):
        if d.t > 0:
            raise RuntimeError("a bug in the controller")
        return real(state, ref)

    d.controller.step = broken
    r.loop.join(10)
    assert not r.loop.is_alive()
    assert [str(e) for e in escaped] == ["a bug in the controller"]  # it escaped run(), after the frames
    after = [m for m in r.spy.frames[n0:] if m.arbitration_id in (1, 2, 3)]
    _zero_then_exit(r, after)
    assert not any(m.enabled for m in r.sim.motors)
    assert math.isfinite(d.t)
