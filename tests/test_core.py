"""The cycle's core without a bus (daemon/loop.py ``receive`` + ``decide``): frames in as values, a
Decision (frames, purge, telemetry row) out. The test is the shell: it stamps replies, hands them in,
and stamps the commands as sent. A bus the core would touch fails the test. Deterministic: no threads,
no sleeps, no wall clock."""

from __future__ import annotations

from dataclasses import replace

import pytest

from ndoarm.daemon import Daemon, load_config
from ndoarm.daemon.requests import Request
from ndoarm.daemon.safety import State
from ndoarm.logs import setup as setup_logs
from ndoarm.motor.dbcgen import codec_for_config

from .conftest import CONFIGS

PLATFORM = CONFIGS / "platform.yaml"
LOG = setup_logs("warning", json=True)
T = 1e-3


class NoBus:
    """Any use of the bus by the core is recorded (and fails the test)."""

    def __init__(self) -> None:
        self.touched: list[str] = []

    def __getattr__(self, name: str):
        self.touched.append(name)
        raise AttributeError(f"the core touched the bus: {name}")


class Shell:
    def __init__(self) -> None:
        self.cfg = load_config(PLATFORM)
        self.codec = codec_for_config(PLATFORM, self.cfg.joints)
        self.bus = NoBus()
        self.d = Daemon(self.cfg, self.bus, self.codec, LOG, pacing="replies")
        self.bus.touched.clear()  # construction may ask for its state; the cycles may not touch it
        self.k = 0

    def replies(self, joints=(0, 1, 2)) -> list[tuple[int, bytes]]:
        # the motors at rest near zero; Damiao-style enabled flag as bench_loop's canned replies
        return [
            self.codec.motor.encode_reply(i, 0.01 * i, 0.0, 0.0, 30.0, 1 if i == 2 else 0) for i in joints
        ]

    def step(self, frames=None, bus_state: str = "error-active", request: Request | None = None):
        d, k = self.d, self.k
        d.k, d.t = k, k * T
        if request is not None:
            d.requests.put(request)
        frames = self.replies() if frames is None else frames
        d.receive([(arb, data, False, False, k * T + 0.0005) for arb, data in frames], k * T)
        dec = d.decide(False, bus_state, k * T)
        d.feedback.commanded(k * T + 0.0008, k)  # the shell's write: the commands leave now
        self.k += 1
        assert self.bus.touched == [], self.bus.touched
        return dec

    def commands(self, dec) -> list:
        return [self.codec.motor.decode_command(arb, data) for arb, data in dec.frames]


@pytest.fixture
def shell() -> Shell:
    return Shell()


def test_idle_polls_with_zero_torque_and_records_a_row(shell):
    dec = shell.step()
    cmds = shell.commands(dec)
    assert [c.kind for c in cmds] == ["command"] * 3 and all(abs(c.t_ff) < 0.005 for c in cmds)
    assert dec.purge is False and dec.row[0] == 0 and dec.row[2] == int(State.IDLE)


def test_enable_then_hold_sends_torque_from_fresh_replies_and_zero_from_stale(shell):
    for _ in range(3):
        shell.step()
    req = Request("enable", {})
    dec = shell.step(request=req)
    assert req.error is None and req.result["state"] == "HOLD", req.error
    assert [c.kind for c in shell.commands(dec)] == ["enter"] * 3
    dec = shell.step()
    assert [c.kind for c in shell.commands(dec)] == ["command"] * 3
    held = shell.commands(dec)
    assert any(abs(c.t_ff) > 0.05 for c in held)  # gravity is held: the shoulder and elbow need torque
    dec = shell.step(frames=shell.replies(joints=(0, 2)))  # joint 1 silent this cycle
    assert all(abs(c.t_ff) < 0.005 for c in shell.commands(dec)) and shell.d.state == State.HOLD
    n = 1
    while shell.d.state != State.FAULT and n < 10:
        dec = shell.step(frames=shell.replies(joints=(0, 2)))
        n += 1
    assert n == shell.cfg.safety.max_missed_replies  # the cycle the last allowed miss was passed
    assert shell.d.state == State.FAULT and shell.d.fault_reason.startswith("reply_timeout: joint 1")
    assert [c.kind for c in shell.commands(dec)] == ["command"] * 3 + ["exit"] * 3


def test_with_predict_missing_a_silent_joint_is_predicted_then_zero_then_a_fault():
    """8n: within predict_missing a missing reply is the model's prediction and the torque goes on; past
    it the cycle sends zero torque; past max_missed_replies the loop FAULTs, as without it."""
    shell = Shell()
    cfg = shell.cfg
    shell.cfg = replace(cfg, controller=replace(cfg.controller, predict_missing=1))
    shell.d = Daemon(shell.cfg, shell.bus, shell.codec, LOG, pacing="replies")
    shell.bus.touched.clear()  # construction may ask for its state
    for _ in range(3):
        shell.step()
    shell.step(request=Request("enable", {}))
    full = shell.commands(shell.step())
    dec = shell.step(frames=shell.replies(joints=(0, 2)))  # joint 1 silent: predicted
    held = shell.commands(dec)
    assert all(abs(a.t_ff - b.t_ff) < 0.02 for a, b in zip(held, full, strict=True))  # gravity still held
    assert abs(held[1].t_ff) > 0.05 and shell.d.safety.counters.predicted_cycles == 1
    dec = shell.step(frames=shell.replies(joints=(0, 2)))  # two in a row: beyond predict_missing
    assert all(abs(c.t_ff) < 0.005 for c in shell.commands(dec))
    assert shell.d.safety.counters.stale_cycles == 1 and shell.d.state == State.HOLD
    dec = shell.step(frames=shell.replies(joints=(0, 2)))
    assert shell.d.state == State.FAULT and shell.d.fault_reason.startswith("reply_timeout: joint 1")


def test_estop_asks_the_shell_to_purge_and_a_bus_off_faults(shell):
    shell.step()
    shell.step(request=Request("enable", {}))
    shell.step()
    dec = shell.step(request=Request("estop", {}))
    assert dec.purge is True and shell.d.state == State.FAULT
    assert [c.kind for c in shell.commands(dec)] == ["command"] * 3 + ["exit"] * 3
    shell.step(request=Request("reset", {}))
    shell.step(request=Request("enable", {}))
    assert shell.d.state == State.HOLD
    shell.step(bus_state="bus-off")
    assert shell.d.state == State.FAULT and shell.d.fault_reason.startswith("bus_error: the bus went bus-off")


def test_a_refused_request_changes_nothing(shell):
    shell.step()
    req = Request("start", {"plan": None, "approach_n": 0, "name": "paper", "from_q": [0, 0, 0]})
    shell.step(request=req)
    assert req.error is not None and req.error.code == "bad_state"
    assert str(req.error).startswith("start needs HOLD, the daemon is IDLE") and shell.d.state == State.IDLE
