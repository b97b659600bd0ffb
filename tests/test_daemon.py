"""ndod core, in one process on python-can's `virtual` bus with the simulated arm in lockstep and the
daemon in `replies` pacing (deterministic in simulated time whatever the machine does). A third bus
instance spies on every frame."""

from __future__ import annotations

import itertools
import math
import signal
import threading
import time

import can
import numpy as np
import pytest

from ndoarm.bus import Bus
from ndoarm.daemon import Daemon, RequestError, load_config
from ndoarm.daemon.safety import State
from ndoarm.daemon.timing import PeriodicTimer, parse_timing
from ndoarm.motor import EXIT_MOTOR_MODE, JointReply
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.sim.config import ErrorEvent, FaultConfig, JointEvent, SimConfig
from ndoarm.sim.server import SimArm
from ndoarm.telemetry import COLUMNS, CsvWriter, load_recording
from ndoarm.trajectory import TrajectoryError

from .support import LOG, PLATFORM, exited, tracking


def test_tracks_the_paper_trajectory_then_stops_and_disables(rig, tmp_path):
    r = rig()
    d = r.daemon
    with pytest.raises(RequestError, match="start needs HOLD"):
        d.start("paper")
    first_row = d.ring.count  # the recording: the rows the ring gained, written as a client would
    res = tracking(r)
    approach = res["approach_s"]
    r.wait(lambda d: d.state == State.HOLD, "trajectory finished", timeout=300)
    rows, _, lost = d.ring.read(first_row)
    # the cycle that started the plan (read from the telemetry: d.t after start() returns may be later)
    t_start = rows[rows[:, COLUMNS.index("state")] == int(State.RUNNING), COLUMNS.index("t")][0]
    assert d.t >= t_start + approach + 10.0 - 2e-3
    writer = CsvWriter(tmp_path / "run.csv")
    writer.write(rows)
    writer.close()
    rec = {"path": writer.path, "rows": writer.rows, "lost": lost}
    assert rec["lost"] == 0 and rec["rows"] > 10000
    data = load_recording(rec["path"])
    running = data["state"] == int(State.RUNNING)
    t = data["t"]
    steady = running & (t >= t_start + approach + 1.0)
    assert steady.sum() > 8000
    err = np.stack([np.abs(data[f"q{j}"] - data[f"q_ref_meas{j}"])[steady] for j in (1, 2, 3)], axis=1)
    print("steady-state max |e| (rad):", err.max(axis=0), "rms:", np.sqrt((err**2).mean(axis=0)))
    assert err.max() < 0.01, err.max(axis=0)
    # the simulated arm's ground truth agrees (it is what the joints really did)
    t_before = d.t  # the loop runs on while this reads: bracket the arm's last time between two reads
    truth = np.array(r.sim.truth)
    t_after = d.t
    assert t_before - 0.01 <= truth[-1, 0] <= t_after + 0.01, (t_before, truth[-1, 0], t_after)
    # stop from HOLD is refused, disable works and the motors leave motor mode
    with pytest.raises(RequestError, match="stop needs RUNNING"):
        d.stop_motion()
    d.disable()
    r.wait(lambda d: not any(m.enabled for m in r.sim.motors), "motors disabled", timeout=10)
    assert d.state == State.IDLE and d.stats_summary()["faults"] == 0


def test_stop_is_smooth_and_ends_in_hold(rig):
    r = rig()
    d = r.daemon
    tracking(r)
    r.wait_sim_time(d.t + 3.0)
    res = d.stop_motion()
    assert res["state"] == "STOPPING"
    r.wait(lambda d: d.state == State.HOLD, "hold after stop", timeout=60)
    rows = d.ring.last(2000)
    qd_ref = rows[:, COLUMNS.index("qd_ref1") : COLUMNS.index("qd_ref3") + 1]
    assert np.abs(np.diff(qd_ref, axis=0)).max() < 0.02  # no velocity step on the way down
    r.wait_sim_time(d.t + 0.5)
    assert max(abs(x) for x in d.qd) < 0.05


def test_a_silent_joint_faults_within_3_cycles_with_zero_torque(rig):
    r = rig(
        SimConfig(pace="lockstep", faults=FaultConfig(silent=(JointEvent(1, 1.0),))), replies_timeout=0.02
    )
    d = r.daemon
    tracking(r)
    r.wait(lambda d: d.state == State.FAULT, "fault", timeout=60)
    assert d.fault_reason.startswith("reply_timeout: joint 1")
    frames = r.spy.wait_for(exited, "exit motor mode to every joint")  # sent in the FAULT's cycle
    # the shoulder's last reply, then count the daemon's command cycles until zero torque + exit
    last_reply = max(i for i, m in enumerate(frames) if m.arbitration_id == 0x12)
    after = frames[last_reply + 1 :]
    cmd_to_shoulder = [m for m in after if m.arbitration_id == 0x2]
    exits = [i for i, m in enumerate(cmd_to_shoulder) if bytes(m.data) == EXIT_MOTOR_MODE]
    assert exits, "no exit-motor-mode frame after the joint went silent"
    # after its last reply: the command computed from that reply, at most 2 more on stale feedback, and the
    # third cycle without a reply sends zero torque, then exit motor mode
    assert exits[0] - 1 <= 3
    zero = cmd_to_shoulder[exits[0] - 1]
    dec = d.codec.motor.decode_command(0x2, bytes(zero.data))
    assert dec.kind == "command" and abs(dec.t_ff) < 0.005
    # the other motors were told the same
    assert any(bytes(m.data) == EXIT_MOTOR_MODE and m.arbitration_id == 0x1 for m in after)
    r.wait(lambda d: not r.sim.motors[0].enabled and not r.sim.motors[2].enabled, "motors off", 10)


def test_a_malformed_reply_is_rejected_and_counted_without_a_fault(rig):
    r = rig(SimConfig(pace="lockstep", faults=FaultConfig(malformed=(JointEvent(2, 1.0),))))
    d = r.daemon
    tracking(r)
    r.wait_sim_time(d.t + 2.0)
    assert d.stats_summary()["rejected_frames"]["length"] == 1
    assert d.state == State.RUNNING


def test_a_nan_reply_faults(rig, monkeypatch):
    r = rig()
    d = r.daemon
    tracking(r)
    real = d.codec.decode
    hit = threading.Event()

    def poisoned(arb, data, *a, **kw):  # the loop passes the flags positionally
        out = real(arb, data, *a, **kw)
        if isinstance(out, JointReply) and out.joint == 0 and d.t > 1.0 and not hit.is_set():
            hit.set()
            return out._replace(velocity=math.nan)
        return out

    monkeypatch.setattr(d.codec, "decode", poisoned)
    r.wait(lambda d: d.state == State.FAULT, "fault", timeout=60)
    assert d.fault_reason.startswith("nonfinite_feedback")


def test_estop_zero_torque_and_exit_in_the_next_cycle(rig):
    r = rig()
    d = r.daemon
    tracking(r)
    r.wait_sim_time(d.t + 1.0)
    n0 = len(r.spy.frames)
    k0 = d.k
    d.estop()
    assert d.state == State.FAULT and d.fault_reason.startswith("estop")
    assert d.k <= k0 + 2
    frames = r.spy.wait_for(exited, "exit motor mode to every joint", n0)
    after = [m for m in frames if m.arbitration_id in (1, 2, 3)]
    exits = [i for i, m in enumerate(after) if bytes(m.data) == EXIT_MOTOR_MODE]
    assert exits and exits[0] <= 3 + 3 + 3  # at most one ordinary cycle, then 3 zero-torque + 3 exit
    r.wait(lambda d: not any(m.enabled for m in r.sim.motors), "motors off", 10)
    with pytest.raises(RequestError, match="enable needs IDLE"):
        d.enable()
    d.reset()
    assert d.state == State.IDLE
    d.enable()  # and it can be enabled again
    assert d.state == State.HOLD


def test_sigterm_stops_with_zero_torque_and_exit(rig):
    r = rig()
    d = r.daemon
    tracking(r)
    r.wait_sim_time(d.t + 0.5)
    n0 = len(r.spy.frames)
    old = signal.signal(signal.SIGTERM, lambda *_: threading.Thread(target=d.shutdown).start())
    try:
        signal.raise_signal(signal.SIGTERM)
        r.loop.join(10)
    finally:
        signal.signal(signal.SIGTERM, old)
    assert not r.loop.is_alive()  # so every frame it sent is in the spy's queue
    after = [m for m in r.spy.frames[n0:] if m.arbitration_id in (1, 2, 3)]
    assert [bytes(m.data) for m in after[-3:]] == [EXIT_MOTOR_MODE] * 3
    zeros = [d.codec.motor.decode_command(m.arbitration_id, bytes(m.data)) for m in after[-6:-3]]
    assert all(z.kind == "command" and abs(z.t_ff) < 0.005 for z in zeros)
    assert not any(m.enabled for m in r.sim.motors)


def test_bad_trajectories_are_rejected_while_the_running_one_continues(rig, tmp_path):
    r = rig()
    d = r.daemon
    tracking(r)
    r.wait_sim_time(d.t + 1.0)
    nan = tmp_path / "nan.csv"
    nan.write_text("t,q1,q2,q3\n0,0,0,0\n1,0.1,nan,0\n2,0.2,0.1,0\n")
    with pytest.raises(TrajectoryError, match=r"row 2: q joint 2 is not finite"):
        d.load(nan)
    far = tmp_path / "far.csv"
    far.write_text("t,q1,q2,q3\n0,0,0,0\n1,0,4.0,0\n2,0,0,0\n")
    with pytest.raises(TrajectoryError, match=r"joint 2: position .* outside"):
        d.load(far)
    fast = tmp_path / "fast.yaml"
    fast.write_text("points:\n  - {t: 0, q: [0, 0, 0]}\n  - {t: 0.2, q: [2.5, 0, 0]}\n")
    with pytest.raises(TrajectoryError, match=r"joint 1: (velocity|acceleration)"):
        d.load(fast)
    back = tmp_path / "back.csv"
    back.write_text("t,q1,q2,q3\n0,0,0,0\n1,0,0,0\n1,0,0,0\n")
    with pytest.raises(TrajectoryError, match=r"row 3: time 1 is not after row 2"):
        d.load(back)
    good = tmp_path / "wave.yaml"
    good.write_text(
        "points:\n  - {t: 0, q: [0, 0, 0]}\n  - {t: 2, q: [0.3, 0.2, -0.2]}\n  - {t: 4, q: [0, 0, 0]}\n"
    )
    assert d.load(good)["name"] == "wave"
    assert d.state == State.RUNNING and d.plan_name == "paper"
    assert {t["name"] for t in d.list_trajectories()} == {"paper", "wave"}
    r.wait_sim_time(d.t + 1.0)
    assert d.state == State.RUNNING and d.stats_summary()["faults"] == 0


def test_enable_is_refused_when_a_joint_is_silent(rig):
    r = rig(
        SimConfig(pace="lockstep", faults=FaultConfig(silent=(JointEvent(2, 0.0),))),
        wait_all=False,
        replies_timeout=0.01,
    )
    with pytest.raises(RequestError, match="joint 2 is silent"):
        r.daemon.enable()
    assert r.daemon.state == State.IDLE


def test_enable_is_refused_when_a_motor_reports_an_error(rig):
    r = rig(SimConfig(pace="lockstep", faults=FaultConfig(errors=(ErrorEvent(0, 0.0, code=2),))))
    r.wait_sim_time(0.02)
    with pytest.raises(RequestError, match="joint 0 reports fault code 0x2"):
        r.daemon.enable()


def test_clock_pacing_runs_and_counts(tmp_path):
    """Clock pacing against a realtime simulated arm: IDLE polling for ~0.3 s of wall time. No timing
    assertions (shared machine); the figures are in bench/bench_loop.py."""
    chan = "daemonclock"  # the one rig of its own in this module (the others are support.Rig's)
    cfg = load_config(PLATFORM)
    sim_bus = can.Bus(interface="virtual", channel=chan)
    sim = SimArm(
        cfg.arm, cfg.joints, codec_for_config(PLATFORM, cfg.joints), SimConfig(pace="realtime"), sim_bus
    )
    stop = threading.Event()
    th = threading.Thread(target=sim.serve_forever, args=(stop,), daemon=True)
    th.start()
    bus = Bus.open("virtual", chan)
    d = Daemon(cfg, bus, codec_for_config(PLATFORM, cfg.joints), LOG, pacing="clock")
    try:
        d.run(max_cycles=300)
    finally:
        stop.set()
        th.join(5)
        sim_bus.shutdown()
        bus.shutdown()
    s = d.stats_summary()
    assert s["cycles"] == 300
    # every deadline up to the last one was either run or skipped, and the skipped ones were counted
    assert s["cycles"] + s["skipped_cycles"] == d.k + 1
    assert all(d.have)


def test_timer_skips_missed_periods_and_counts_them():
    t = PeriodicTimer(0.002)
    t.start()
    ks = []
    for n in range(6):
        k, _ = t.wait()
        ks.append(k)
        if n == 2:
            time.sleep(0.0105)  # overrun by ~5 periods
    # (a hypervisor freeze may skip more; never fewer, and never a deadline run twice or back to back)
    assert ks[3] - ks[2] >= 5 and t.overruns >= 1 and t.skipped >= 4
    assert all(b > a for a, b in itertools.pairwise(ks))
    assert t.skipped == ks[-1] + 1 - len(ks)  # every deadline was run or counted as skipped


def test_timing_config_errors():
    from ndoarm.config import ConfigError

    with pytest.raises(ConfigError, match=r"timing\.pacing: expected one of clock, replies"):
        parse_timing({"pacing": "fast"})
    with pytest.raises(ConfigError, match=r"timing\.rt\.sched_fifo_priority: expected 1..99"):
        parse_timing({"rt": {"sched_fifo_priority": 200}})


def test_a_motor_fault_faults_with_its_name(rig):
    r = rig(SimConfig(pace="lockstep", faults=FaultConfig(errors=(ErrorEvent(0, 1.0, code=2),))))
    d = r.daemon
    tracking(r)
    r.wait(lambda d: d.state == State.FAULT, "fault", timeout=60)
    assert d.fault_reason == "motor_fault: joint 0 reports code 0x2 (over-current)"
    assert d.status()["joints"][0]["fault_name"] == "over-current"


def test_a_hot_motor_warns_and_a_too_hot_one_is_not_enabled(rig):
    r = rig(SimConfig(pace="lockstep", temperature=70.0))
    r.wait_sim_time(0.05)
    assert all(j["temperature_warning"] for j in r.daemon.status()["joints"])
    r.daemon.enable()  # a warning, not a refusal
    r.daemon.disable()
    r2 = rig(SimConfig(pace="lockstep", temperature=85.0))
    r2.wait_sim_time(0.05)
    with pytest.raises(RequestError, match="joint 0 at 85 degC"):
        r2.daemon.enable()


def test_a_power_cut_of_every_motor_faults_and_reset_then_enable_work_once_they_answer(rig):
    sim = SimConfig(pace="lockstep", q0=(0.0, 0.0, 0.0), faults=FaultConfig(power_cuts=((1.0, 0.1),)))
    r = rig(sim, replies_timeout=0.02)
    d = r.daemon
    tracking(r)
    r.wait(lambda d: d.state == State.FAULT, "fault", timeout=60)
    assert d.fault_reason.startswith("reply_timeout: no motor answers"), d.fault_reason
    frames = r.spy.wait_for(exited, "exit motor mode to every joint")
    for cmd_id in (1, 2, 3):
        mine = [m for m in frames if m.arbitration_id == cmd_id]
        exits = [i for i, m in enumerate(mine) if bytes(m.data) == EXIT_MOTOR_MODE]
        assert (
            exits and abs(d.codec.motor.decode_command(cmd_id, bytes(mine[exits[0] - 1].data)).t_ff) < 0.005
        )
    r.wait(lambda d: d.t > 1.2 and d.ages == [0, 0, 0], "the motors answering again", timeout=60)
    assert not any(m.enabled for m in r.sim.motors)  # back from a power cut: disabled, as at power-up
    d.reset()
    d.enable()
    assert d.state == State.HOLD
