"""Helpers the test modules share, so that no test module imports another: waiting for a condition
(``until``, ``wait_until``: the one place a test polls), the spy on a python-can bus (``Spy``), ndod's
loop in process on a virtual bus (``Rig``, and its ``rig`` fixture in conftest.py), ndod as a process
(``Ndod``), ndoctl in-process (``run``), raw socket lines (``_raw``), streaming from another process
(``run_streamer``, ``Recorder``, ``check_stopped_stream``)."""

from __future__ import annotations

import itertools
import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import can
import numpy as np

from ndoarm.bus import Bus
from ndoarm.cli import main as ndoctl
from ndoarm.client import Arm
from ndoarm.daemon import Daemon, load_config
from ndoarm.daemon.feedback import JointFeedback
from ndoarm.daemon.homing_config import parse_homing
from ndoarm.daemon.requests import Request
from ndoarm.daemon.safety import State
from ndoarm.daemon.safety_config import SafetyConfig
from ndoarm.ipc import Client, IpcError
from ndoarm.logs import setup as setup_logs
from ndoarm.motor import EXIT_MOTOR_MODE, JointReply
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.sim.config import SimConfig
from ndoarm.sim.inject import make_inject
from ndoarm.sim.server import SimArm

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
PLATFORM = CONFIGS / "platform.yaml"
LOG = setup_logs("warning", json=True)
HANG = (0.0, -1.5707963, 0.0)  # the platform arm hanging at rest
LSB = 25.0 / 65535  # one 16-bit position step of the platform's motors (+-12.5 rad)
BANDS = {"joints": [{"method": "band", "band": b} for b in ([-0.3, 0.3], [-1.9, -1.25], [-0.3, 0.3])]}
INJECT_ID = 0x1F0ADA00  # the simulated arm's injection frame (sim.inject_id), as the HIL suite sends it
SAFETY_LIMITS = ((-3.0, 3.0), (-1.7, 1.7), (-2.6, 2.6))
SAFETY_CFG = SafetyConfig(torque_limit=(18.0, 18.0, 7.0), position_limits=SAFETY_LIMITS)
POLL_S = 0.002  # how often a wait looks at its condition (CHOSEN: a cycle or two of ndod's 1 kHz loop)


def until(cond: Callable[[], bool], timeout: float = 30.0, poll: float = POLL_S) -> bool:
    """Poll ``cond`` (the event is another thread's or process's) until it holds: True, or False once
    ``timeout`` s have passed. The deadline only bounds a failing test: a passing one waits for the event."""
    t_end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > t_end:
            return False
        time.sleep(poll)
    return True


def wait_until(cond: Callable[[], bool], what: str, timeout: float = 30.0, poll: float = POLL_S) -> None:
    """``until``, failing the test with ``what`` on the deadline."""
    if not until(cond, timeout, poll):
        raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


class Spy(can.Listener):
    """Every frame a python-can bus instance sees, in order.

    Given its (virtual) bus, ``frames`` first takes every frame waiting in the bus's receive queue: a
    virtual bus's send() has put the frame in every other instance's queue before it returns, so
    ``frames`` holds every frame sent, by any thread, before the call. There is no listener thread to
    catch up with; what a test waits for is a frame (``wait_for``). Without a bus it is a Listener for a
    ``can.Notifier`` (a SocketCAN socket's receive buffer holds too few frames to be read only when
    asked)."""

    def __init__(self, bus: can.BusABC | None = None) -> None:
        self.bus = bus
        self._frames: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self._frames.append(msg)

    @property
    def frames(self) -> list[can.Message]:
        if self.bus is not None:
            while (m := self.bus.recv(0.0)) is not None:
                self._frames.append(m)
        return self._frames

    def wait_for(
        self, cond: Callable[[list[can.Message]], bool], what: str, start: int = 0, timeout: float = 30.0
    ) -> list[can.Message]:
        """The frames from index ``start`` on, once ``cond`` holds for them."""
        wait_until(lambda: cond(self.frames[start:]), what, timeout)
        return self.frames[start:]


def exited(frames: list[can.Message], ids: tuple[int, ...] = (1, 2, 3)) -> bool:
    """Every motor in ``ids`` was sent exit motor mode among ``frames``."""
    told = {m.arbitration_id for m in frames if bytes(m.data) == EXIT_MOTOR_MODE}
    return all(i in told for i in ids)


def joint_reply(joint: int, q: float, qd: float) -> JointReply:
    return JointReply(joint, q, qd, 0.0, 30.0, 0, True, q)


def feed_replies(fb: JointFeedback, k: int, q: tuple, qd: tuple, stamp: float | None = None) -> str | None:
    """Cycle ``k`` of the feedback checks with every joint's reply (answering cycle k-1's command): the
    inconsistency found, or None."""
    fb.commanded(float(k) - 0.5, k - 1)
    for i in range(3):
        fb.on_reply(joint_reply(i, q[i], qd[i]), float(k) if stamp is None else stamp, float(k))
    fb.end_read(k, False)
    return fb.inconsistency


_chan = itertools.count()


class Rig:
    """ndod's loop in this process on python-can's ``virtual`` bus, with the simulated arm in lockstep
    and the loop in ``replies`` pacing (deterministic in simulated time whatever the machine does), and a
    third bus instance that sees every frame (``spy``).

    The arm does not advance on its own after ``lockstep_idle_advance_s`` of wall time without a frame
    (unless a test sets it): the loop here is alive, and a test process starved for a second on a loaded
    machine let the arm run 24 periods ahead of it (the ground-truth check of test_daemon.py). A
    ``replies_timeout`` below the default is wall time too: a silent motor is known only by it."""

    def __init__(
        self, sim: SimConfig, replies_timeout: float = 0.5, homing: dict | None = None, edit=None
    ) -> None:
        chan = f"daemontest{next(_chan)}"
        if sim.lockstep_idle_advance_s == SimConfig().lockstep_idle_advance_s:
            sim = replace(sim, lockstep_idle_advance_s=None)
        cfg = load_config(PLATFORM)
        cfg = replace(cfg, timing=replace(cfg.timing, pacing="replies", replies_timeout_s=replies_timeout))
        if homing is not None:
            cfg = replace(cfg, homing=parse_homing(homing, cfg.joints, cfg.safety.torque_limit))
        if edit is not None:
            cfg = edit(cfg)
        self.cfg = cfg
        self.sim_bus = can.Bus(interface="virtual", channel=chan)
        self.spy_bus = can.Bus(interface="virtual", channel=chan)
        self.spy = Spy(self.spy_bus)
        self.sim = SimArm(cfg.arm, cfg.joints, codec_for_config(PLATFORM, cfg.joints), sim, self.sim_bus)
        self.stop_sim = threading.Event()
        self.sim_thread = threading.Thread(target=self.sim.serve_forever, args=(self.stop_sim,), daemon=True)
        self.bus = Bus.open("virtual", chan)
        self.daemon = Daemon(cfg, self.bus, codec_for_config(PLATFORM, cfg.joints), LOG)
        self.loop = threading.Thread(target=self.daemon.run, daemon=True)

    def start(self, wait_all: bool = True) -> Rig:
        self.sim_thread.start()
        self.loop.start()
        if wait_all:
            self.wait(lambda d: d.running and all(d.have), "first replies")
        else:
            self.wait(lambda d: d.running and d.k > 20, "20 cycles")
        return self

    def wait(self, cond, what: str, timeout: float = 120.0) -> None:
        if not until(lambda: cond(self.daemon), timeout):
            raise AssertionError(f"timed out waiting for {what}; status {self.daemon.status()}")

    def wait_sim_time(self, t: float) -> None:
        self.wait(lambda d: d.t >= t, f"t >= {t}")

    def in_cadence(self, reqs: list[Request], every: int = 10, timeout: float = 120.0) -> list[Request]:
        """The loop takes ``reqs`` one every ``every`` cycles: each is put on its request queue from its
        own thread, at the end of a cycle (Daemon.on_cycle), so the cadence is the loop's whatever the
        machine does to the test's thread (a setpoint sent from here once the loop's time had come could
        be late by a holdover: a race). The requests, once the loop has carried out the last one."""
        d, n = self.daemon, itertools.count(1)
        prev = d.on_cycle

        def put(d: Daemon) -> None:
            i, due = divmod(next(n), every)
            if due == 0 and i <= len(reqs):
                d.requests.put(reqs[i - 1])

        d.on_cycle = put
        try:
            wait_until(reqs[-1].done.is_set, f"the loop to take {len(reqs)} requests", timeout)
        finally:
            d.on_cycle = prev
        return reqs

    def close(self) -> None:
        self.daemon.shutdown()
        self.loop.join(5)
        self.stop_sim.set()
        self.sim_thread.join(5)
        for b in (self.sim_bus, self.spy_bus):
            b.shutdown()
        self.bus.shutdown()


def setpoint(q, qd=None, on_done=None) -> Request:
    """A setpoint request as Daemon.setpoint makes it (for Rig.in_cadence)."""
    return Request("setpoint", {"q": list(q), "qd": None if qd is None else list(qd), "qdd": None}, on_done)


def inject_sim(**kw) -> SimConfig:
    """A lockstep arm hanging at rest that takes injections on INJECT_ID."""
    return SimConfig(pace="lockstep", q0=HANG, inject_id=INJECT_ID, **kw)


def inject(r: Rig, op: int, joint: int, value: float) -> None:
    """Put an injection (sim/inject.py) on the rig's bus."""
    r.spy_bus.send(
        can.Message(arbitration_id=INJECT_ID, is_extended_id=True, data=make_inject(op, joint, value))
    )


def tracking(r: Rig) -> dict:
    """Enable and start the paper trajectory: the start's answer."""
    d = r.daemon
    d.enable()
    res = d.start("paper")
    assert res["state"] == "RUNNING" and res["approach_s"] >= 0.5
    return res


BIN = Path(sys.executable).parent


def _config(tmp: Path, throttle: bool = False, extra: str = "") -> Path:
    p = tmp / "test-sim.yaml"
    p.write_text(
        f"extends: {CONFIGS / 'sim.yaml'}\n"
        f"timing: {{throttle: {str(throttle).lower()}}}\n"
        "safety: {approach_speed: 2.0}\n" + extra
    )
    return p


class Ndod:
    def __init__(
        self,
        tmp: Path,
        env: dict[str, str] | None = None,
        throttle: bool = False,
        pacing: str | None = None,
        yaml: str = "",
        args: tuple[str, ...] = (),
    ) -> None:
        self.sock = tmp / "ndod.sock"
        self.cfg = _config(tmp, throttle, yaml)
        self.log = (tmp / "ndod.log").open("w")
        extra = [*(["--pacing", pacing] if pacing else []), *args]
        self.proc = subprocess.Popen(
            [str(BIN / "ndod"), "--config", str(self.cfg), "--socket", str(self.sock), *extra],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            env={**os.environ, **(env or {})},
        )

        def up() -> bool:  # answering, every motor heard; or gone
            if self.proc.poll() is not None:
                return True
            if not self.sock.exists():
                return False
            try:
                with Client(self.sock) as c:
                    return all(j["reply_age_cycles"] is not None for j in c.call("status")["joints"])
            except IpcError:
                return False

        if not (until(up, 30, 0.05) and self.proc.poll() is None):
            raise RuntimeError(f"ndod did not come up: {(tmp / 'ndod.log').read_text()[-2000:]}")

    def ctl(self, *args: str) -> list[str]:
        return [*args, "--socket", str(self.sock)]

    def status(self) -> dict:
        with Client(self.sock) as c:
            return c.call("status")

    def wait_status(
        self, cond: Callable[[dict], bool], what: str, timeout: float = 60, poll: float = 0.05
    ) -> dict:
        """The status once ``cond`` holds for it (polled over the socket every ``poll`` s)."""
        last: list[dict] = []

        def ok() -> bool:
            last[:] = [self.status()]
            return cond(last[0])

        if not until(ok, timeout, poll):
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}; status {last[0]}")
        return last[0]

    def wait_state(self, state: str, timeout: float = 60) -> dict:
        return self.wait_status(lambda st: st["state"] == state, f"state {state}", timeout)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        return self.proc.returncode


def run(capsys, argv: list[str]) -> tuple[int, str, str]:
    rc = ndoctl(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def _raw(path: Path, data: bytes, timeout: float = 5.0) -> list[dict]:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    s.connect(str(path))
    try:
        s.sendall(data)
        s.shutdown(socket.SHUT_WR)
        buf = b""
        while True:
            try:
                chunk = s.recv(65536)
            except TimeoutError:
                break
            if not chunk:
                break
            buf += chunk
    finally:
        s.close()
    return [json.loads(x) for x in buf.splitlines() if x.strip()]


class Recorder:
    """The daemon's telemetry rows, read in a thread until ``stop``."""

    def __init__(self, sock, timeout: float = 10.0) -> None:
        self.rows: list[np.ndarray] = []
        self.done = threading.Event()
        self.sock, self.timeout = sock, timeout
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self) -> None:
        for batch, _ in Arm(self.sock, timeout=self.timeout).telemetry_batches():
            self.rows.append(batch)
            if self.done.is_set():
                return

    def stop(self) -> np.ndarray:
        self.done.set()
        self.th.join(self.timeout)
        return np.concatenate(self.rows)


def run_streamer(script: str, sock, timeout: float) -> dict:
    p = subprocess.run(
        [sys.executable, "-c", script, str(sock)], capture_output=True, text=True, timeout=timeout
    )
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def check_stopped_stream(r: np.ndarray, out: dict, hold_q: list[float]) -> tuple[float, float, float]:
    """The stream's 50 setpoints and its refusal, then a smooth stop to rest near the last setpoint:
    (qd_ref when the stream stopped, peak deceleration, drift past the last setpoint)."""
    assert out["sent"] == 50 and out["state"] == "STREAMING", out  # the refusal did not end the stream
    assert (
        out["refused"][0] == "refused"
        and "joint 1 setpoint +5.0000 rad outside its limits" in out["refused"][1]
    )
    state, q_ref, qd_ref, q = r[:, 2], r[:, 11], r[:, 14], r[:, 5]
    streaming = state == int(State.STREAMING)
    assert streaming.sum() > 400 and (state == int(State.STOPPING)).any()
    after = np.nonzero(streaming)[0][-1]
    acc = float(np.abs(np.diff(qd_ref[after - 5 :])).max() / 1e-3)
    drift = abs(hold_q[0] - out["last"][0])
    assert acc <= 50.0 + 1e-6  # decelerated within streaming.max_accel: no lunge
    assert abs(qd_ref[-1]) < 1e-9 and abs(qd_ref[after]) > 0.1  # it was moving when the stream stopped
    assert drift < abs(qd_ref[after]) * (0.1 + 0.2 / 2) + 0.02  # |qd| (holdover_s + stop_time_s / 2)
    assert np.abs(q - q_ref)[streaming].max() < 0.02
    return float(qd_ref[after]), acc, drift
