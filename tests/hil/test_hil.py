"""HIL: ndod, ndo-simarm and ndoctl as separate processes on vcan0 (python-can socketcan interface,
kernel CAN_RAW sockets and filters). Deterministic: ndod in `replies` pacing, ndo-simarm in `lockstep`,
so a slow emulated guest changes how long a test takes, not what it measures. A trajectory run to HOLD on
the platform arm, its ground truth, a contact and a second daemon refused are in test_hil_platform.py."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from ndoarm.config import load_yaml
from ndoarm.motor import EXIT_MOTOR_MODE, parse_joints
from ndoarm.motor.dbcgen import codec_for_config

from .conftest import ACCEL, SLOW, T_START

RUN_TIMEOUT = 1800.0 if SLOW else 120.0


def _print(*a: object) -> None:
    print(*a, flush=True)


def _last_reply_then_exit(frames, reply_id: int, cmd_id: int) -> tuple[int, bytes]:
    """How many command frames the daemon sent a joint after its last reply before "exit motor mode"."""
    last = max(i for i, m in enumerate(frames) if m.arbitration_id == reply_id)
    cmds = [m for m in frames[last + 1 :] if m.arbitration_id == cmd_id]
    exits = [i for i, m in enumerate(cmds) if bytes(m.data) == EXIT_MOTOR_MODE]
    assert exits, "no exit-motor-mode frame after the last reply"
    return exits[0], bytes(cmds[exits[0] - 1].data)


def test_kill_9_the_arm_faults_within_3_cycles_then_a_dead_daemon_is_reported(hil):
    hil.watch_bus()
    cfg = hil.config()
    sim = hil.simarm(cfg, truth=False)
    nd = hil.ndod(cfg)
    hil.ctl("enable")
    hil.ctl("start", "paper")
    hil.wait_for(lambda: hil.status()["t"] > 1.0, "1 s of tracking", RUN_TIMEOUT)
    sim.signal(signal.SIGKILL)
    st = hil.wait_state("FAULT", T_START)
    assert st["fault"].startswith("reply_timeout")
    frames = hil.spy_caught_up()
    codec = codec_for_config(cfg, parse_joints(load_yaml(cfg)["joints"]))
    for joint, (reply_id, cmd_id) in enumerate(((0x11, 0x1), (0x12, 0x2), (0x13, 0x3))):
        n, zero = _last_reply_then_exit(frames, reply_id, cmd_id)
        # the command computed from the last reply, at most two more on stale feedback, then zero torque
        assert n - 1 <= 3, (joint, n)
        assert abs(codec.motor.decode_command(cmd_id, zero).t_ff) < 0.005
    nd.signal(signal.SIGKILL)
    nd.p.wait(30)
    r = hil.ctl("status", check=False)
    assert r.returncode == 3 and "connection refused" in r.stderr


def test_kill_9_the_daemon_and_the_motors_time_out(hil):
    idle = 10.0 if SLOW else 1.0  # a live daemon in an emulated guest can stall for seconds
    cfg = hil.config(idle_advance_s=idle)
    hil.watch_bus()
    sim = hil.simarm(cfg)  # lockstep; once the host has been silent this long its time goes on by itself
    nd = hil.ndod(cfg)
    hil.ctl("enable")
    hil.ctl("start", "paper")
    hil.wait_for(lambda: hil.status()["t"] > 0.5, "0.5 s of tracking", RUN_TIMEOUT)
    nd.signal(signal.SIGKILL)
    nd.p.wait(30)
    n_frames = len(hil.spy.frames)
    time.sleep(idle + (15.0 if SLOW else 2.0))
    # nothing commands the bus any more
    assert not [m for m in hil.spy.frames[n_frames:] if m.arbitration_id in (1, 2, 3)]
    assert sim.stop() == 0
    truth = np.genfromtxt(hil.tmp / "truth.csv", delimiter=",", names=True)
    assert truth["timed_out1"][-1] == 1 and truth["timed_out2"][-1] == 1 and truth["timed_out3"][-1] == 1
    for j in (1, 2, 3):
        assert truth[f"tau{j}"][-1] == 0.0
        live = np.nonzero(truth[f"enabled{j}"] > 0)[0]
        out = np.nonzero(truth[f"timed_out{j}"] > 0)[0]
        assert live.size and out.size
    _print(f"HIL ({ACCEL}): the simulated motors zeroed their torque on their 50 ms command timeout")


def test_reply_loss_is_ridden_out_and_a_silent_joint_faults(hil):
    cfg = hil.config(
        "  faults:\n    drop_bursts: [{joint: 0, time: 0.8, count: 2}]\n    silent: [{joint: 2, time: 2.0}]\n"
    )
    sim = hil.simarm(cfg, truth=False)
    hil.ndod(cfg)
    hil.ctl("enable")
    hil.ctl("start", "paper")
    st = hil.wait_state("FAULT", RUN_TIMEOUT)
    assert st["fault"].startswith("reply_timeout: joint 2"), st["fault"]
    assert st["t"] >= 1.5  # the two lost replies of joint 0 at 0.8 s did not fault it
    r = hil.ctl("enable", check=False)
    assert r.returncode == 1 and "enable needs IDLE" in r.stderr
    hil.ctl("reset")
    r = hil.ctl("enable", check=False)
    assert r.returncode == 1 and "joint 2 is silent" in r.stderr  # refuses to enable with a silent joint
    assert sim.alive()


@pytest.mark.skipif(
    SLOW, reason=f"real-time HIL needs native vcan0 or a hardware-KVM guest; this guest is {ACCEL}"
)
def test_realtime_clock_pacing_at_1khz(hil):
    cfg = hil.config("timing: {pacing: clock}\n")  # (top level: replaces the timing section's pacing)
    hil.simarm(cfg, "--pace", "realtime", truth=False)
    hil.ndod(cfg)
    hil.ctl("enable")
    hil.ctl("start", "paper")
    hil.wait_for(lambda: hil.status()["t"] > 5.0, "5 s of the loop's clock", RUN_TIMEOUT)
    st = hil.status()
    stats = hil.stats()
    _print(f"real-time HIL: state {st['state']}, {stats['cycles']} cycles, lateness {stats['lateness']}")
    assert st["state"] in ("RUNNING", "HOLD"), st
