"""Issue 23's motion findings, each reproduced (they failed on 60b16cd): a stream begun with no setpoint
moved the arm towards q = 0; a stream that went silent near a limit coasted the arm past it; the
approach to a trajectory that starts accelerating swung 3 rad; and the errors named times in the plan,
not in the user's file. In one process, the simulated arm in lockstep (deterministic)."""

from __future__ import annotations

import numpy as np
import pytest

from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.plans import TrajectoryStore
from ndoarm.daemon.requests import Request
from ndoarm.daemon.safety import State
from ndoarm.sim.config import SimConfig
from ndoarm.trajectory import Waypoints

from .support import HANG, PLATFORM, setpoint

Q1, QREF1 = 5, 11  # telemetry columns q1, q_ref1 (joint 0)


def test_stream_begin_without_a_setpoint_holds_the_pose(rig):
    """Finding 1: after 1 s the shoulder was at -1.25 rad instead of the held -1.57."""
    r = rig(SimConfig(pace="lockstep", q0=HANG))
    d = r.daemon
    d.enable()
    held = d.hold_q
    d.stream_begin()
    n0 = d.ring.count
    r.wait_sim_time(d.t + 1.0)
    rows, _, _ = d.ring.read(n0)
    q = rows[:, 5:8]
    q_ref = rows[:, 11:14]
    assert np.max(np.abs(q_ref - np.array(held))) < 1e-12  # the reference never moved
    assert np.max(np.abs(q - np.array(held))) < 2e-3, np.max(np.abs(q - np.array(held)))
    assert d.state == State.STREAMING  # still waiting for its first setpoint, holding


def test_a_stream_that_goes_silent_near_a_limit_stops_inside_it(rig):
    """Finding 2: yaw streamed 0 -> 2.9 rad at 2 rad/s in 100 Hz setpoints, then nothing: the reference
    coasted on and the arm faulted position_limit at 3.02-3.07 rad (limit 3.0)."""
    r = rig(SimConfig(pace="lockstep", q0=HANG))
    d = r.daemon
    d.enable()
    d.stream_begin()
    n0 = d.ring.count
    xs = [min(2.9, 2.0 * i / 100.0) for i in range(1, 146)]  # 100 Hz, to 2.9 (i = 145)
    reqs = r.in_cadence([setpoint((x, HANG[1], 0.0), qd=(2.0, 0.0, 0.0)) for x in xs], every=10)
    assert [q.error for q in reqs] == [None] * len(xs)
    r.wait(lambda d: d.state in (State.HOLD, State.FAULT), "the stop after the holdover", timeout=60)
    assert d.state == State.HOLD, d.fault_reason
    rows, _, _ = d.ring.read(n0)
    _, hi = d.cfg.safety.position_limits[0]
    assert rows[:, QREF1].max() <= hi - d.cfg.safety.limit_margin + 1e-9
    assert rows[:, Q1].max() < hi, rows[:, Q1].max()


def _wave() -> Waypoints:
    """docs/client.md's first example."""
    t = np.linspace(0.0, 2.0, 21)
    q = np.stack([0.3 * np.sin(np.pi * t), -1.4 + 0.1 * t, 0.2 * t], axis=1)
    return Waypoints(t, q, None, None)


def _store(d) -> TrajectoryStore:
    return TrajectoryStore(d.cfg.safety, d.cfg.arm.scaled(d.cfg.controller.hbar), d.T)


@pytest.fixture
def cfg():
    from ndoarm.daemon import load_config

    class D:
        pass

    d = D()
    d.cfg = load_config(PLATFORM)
    d.T = d.cfg.controller.period
    return d


def test_the_approach_does_not_swing(cfg):
    """Finding 3: from the pose the paper trajectory leaves, `wave` was refused with a 3 rad swing
    ("t=1.585 s joint 1: position 3.0025 rad outside [-3, 3]", a time in the plan)."""
    store = _store(cfg)
    store.load("wave", _wave())
    start = (0.30, -1.20, 0.28)
    plan, n = store.plan("wave", start)
    m = cfg.cfg.safety.approach_margin
    first = plan.q[n]
    for j in range(3):
        lo = min(start[j], first[j]) - m
        hi = max(start[j], first[j]) + m
        assert lo - 1e-9 <= plan.q[:n, j].min() and plan.q[:n, j].max() <= hi + 1e-9, j


def test_an_approach_that_would_swing_is_refused_in_the_files_terms(cfg):
    """A file that starts moving fast, far from the arm: refused naming the file's start and what to do,
    not a time inside the plan."""
    store = _store(cfg)
    t = np.linspace(0.0, 0.2, 3)
    q = np.stack([-2.0 + 9.5 * t, -1.4 + 0 * t, 0 * t], axis=1)  # 9.5 rad/s from its first row
    qd = np.stack([9.5 + 0 * t, 0 * t, 0 * t], axis=1)
    store.load("fast", Waypoints(t, q, qd, None))
    with pytest.raises(RequestError) as ei:
        store.plan("fast", (2.0, -1.4, 0.0))
    msg = str(ei.value)
    assert "fast starts with" in msg and "qd = " in msg and "start it at rest" in msg.lower(), msg
    assert "t=1." not in msg  # no time inside the plan


def test_a_plan_error_names_the_time_in_the_file(cfg):
    """An error past the approach names the file's time (the approach's length taken off)."""
    store = _store(cfg)
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[1.0, -1.4, 0.0], [1.0, -1.4, 0.0], [0.0, -1.4, 0.0]])
    store.load("still", Waypoints(t, q, None, None))
    safety = cfg.cfg.safety
    from dataclasses import replace

    # the same file against tighter limits: it leaves them after its first second
    lims = ((0.5, 3.0), safety.position_limits[1], safety.position_limits[2])
    store.safety = replace(safety, position_limits=lims)
    with pytest.raises(RequestError) as ei:
        store.plan("still", (1.0, -1.4, 0.0))
    msg = str(ei.value)
    assert " s in the file" in msg, msg
    t_file = float(msg.split("t=")[1].split(" s in the file")[0])
    assert 1.0 < t_file < 2.0, msg


def test_the_operators_stop_ends_a_stream_smoothly(rig):
    """Review: `stop` was refused while STREAMING ("stop needs RUNNING"); it now ends the stream as
    stream_end does (the smooth stop, then HOLD)."""
    r = rig(SimConfig(pace="lockstep", q0=HANG))
    d = r.daemon
    d.enable()
    d.stream_begin()
    stop = Request("stop", {})  # 10 ms after the last setpoint: the stream still on (holdover 0.1 s)
    reqs = r.in_cadence([*(setpoint((0.005 * i, HANG[1], 0.0)) for i in range(1, 11)), stop], every=10)
    assert [q.error for q in reqs] == [None] * 11
    assert stop.result["state"] == "STOPPING"
    r.wait(lambda d: d.state in (State.HOLD, State.FAULT), "the stop", timeout=60)
    assert d.state == State.HOLD, d.fault_reason
