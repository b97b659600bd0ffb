"""Streaming setpoints: the per-setpoint check, the reference between setpoints (C1, one interval
behind), the holdover's smooth stop to rest; in the daemon with the simulated arm."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from ndoarm.daemon import RequestError
from ndoarm.daemon.safety import State
from ndoarm.daemon.streaming import Stream, StreamingConfig, check_setpoint
from ndoarm.sim.config import SimConfig

from .support import HANG, setpoint

LIMS = ((-3.0, 3.0), (-1.7, 1.7), (-2.6, 2.6))
VEL = (10.0, 10.0, 10.0)


def test_a_setpoint_is_checked_against_limits_and_the_step_bound():
    q, qd, qdd = check_setpoint({"q": [0.1, -1.5, 0.0]}, (0.1, -1.52, 0.0), LIMS, VEL, 0.05)
    assert q == (0.1, -1.5, 0.0) and qd is None and qdd is None
    with pytest.raises(ValueError, match=r"joint 1 setpoint -1.8000 rad outside its limits \[-1.7, 1.7\]"):
        check_setpoint({"q": [0.0, -1.8, 0.0]}, (0.0, -1.69, 0.0), LIMS, VEL, 0.5)
    with pytest.raises(ValueError, match=r"joint 0 .* is \+0.2000 rad from the previous one"):
        check_setpoint({"q": [0.2, -1.5, 0.0]}, (0.0, -1.5, 0.0), LIMS, VEL, 0.05)
    with pytest.raises(ValueError, match=r"qd\[2\]: expected a finite number"):
        check_setpoint({"q": [0, 0, 0], "qd": [0, 0, float("nan")]}, (0, 0, 0), LIMS, VEL, 0.05)
    with pytest.raises(ValueError, match="velocity"):
        check_setpoint({"q": [0, 0, 0], "qd": [0, 11, 0]}, (0, 0, 0), LIMS, VEL, 0.05)


def test_the_reference_is_smooth_between_100_hz_setpoints_and_stops_on_holdover():
    T = 1e-3
    s = Stream(StreamingConfig(), T, (0.0, 0.0, 0.0), 0)
    q_ref, qd_ref = [], []
    for k in range(1, 1500):
        t = k * T
        if k % 10 == 0 and t < 1.0:  # 100 Hz, a 1 Hz cosine from rest, then nothing
            x = 0.15 * (1.0 - math.cos(2 * math.pi * t))
            s.on_setpoint(k, (x, 0.0, 0.0), None, None)
        if s.expired(k):
            break
        r = s.reference(k)
        q_ref.append(r.q[0])
        qd_ref.append(r.qd[0])
    assert 1.0 + 0.1 - 0.02 < k * T < 1.0 + 0.1 + 0.02  # the holdover fired ~0.1 s after the last one
    dq = np.diff(q_ref) / T
    assert np.max(np.abs(np.diff(qd_ref))) / T <= 50.0 + 1e-6  # rad/s^2 (streaming.max_accel): no lunge
    assert np.max(np.abs(dq - np.array(qd_ref[1:]))) < 0.05  # qd_ref is q_ref's slope
    ideal = [0.15 * (1.0 - math.cos(2 * math.pi * (i + 1) * T)) for i in range(len(q_ref))]
    lag = np.abs(np.array(q_ref[50:900]) - np.array(ideal[40:890]))  # one 10 ms interval behind
    assert lag.max() < 0.01, lag.max()


def _sine(n: int, rate_hz: float = 100.0) -> list[tuple[float, float, float]]:
    """``n`` setpoints at ``rate_hz`` of a 0.5 Hz cosine from rest."""
    xs = (0.15 * (1.0 - math.cos(2 * math.pi * 0.5 * i / rate_hz)) for i in range(1, n + 1))
    return [(x, HANG[1] + 0.5 * x, x) for x in xs]


def test_streaming_in_the_daemon_then_a_holdover_decelerates_to_rest_and_holds(rig):
    r = rig(SimConfig(pace="lockstep", q0=HANG))
    d = r.daemon
    with pytest.raises(RequestError, match="stream_begin needs HOLD"):
        d.stream_begin()
    d.enable()
    res = d.stream_begin()
    assert res["state"] == "STREAMING" and d.state == State.STREAMING
    n0 = d.ring.count
    after: list[State] = []  # the state once the refused one was taken
    bad = setpoint((2.0, HANG[1], 0.0), on_done=lambda _: after.append(d.state))
    # 0.5 s at 100 Hz, stopping mid-motion (at its fastest, 0.47 rad/s), then one 10 ms later too far
    reqs = r.in_cadence([*map(setpoint, _sine(50)), bad], every=10)
    assert [q.error for q in reqs[:-1]] == [None] * 50
    assert isinstance(bad.error, RequestError)
    assert re.search(r"setpoint refused: joint 0 .* from the previous one", str(bad.error)), bad.error
    assert after == [State.STREAMING]  # a refused setpoint changes nothing
    r.wait(lambda d: d.state == State.HOLD, "the holdover's stop", timeout=60)
    rows, _, _ = d.ring.read(n0)
    cols = {name: i for i, name in enumerate(("k", "t", "state"))}
    state = rows[:, cols["state"]]
    q_ref, qd_ref = rows[:, 11], rows[:, 14]  # q_ref1, qd_ref1
    assert (state == int(State.STREAMING)).sum() > 550 and (state == int(State.STOPPING)).any()
    assert np.max(np.abs(np.diff(qd_ref))) / d.T <= 50.0 + 1e-6  # rad/s^2 (max_accel): no lunge, stop too
    assert abs(qd_ref[-1]) < 1e-9 and state[-1] == int(State.HOLD)
    e = np.abs(rows[:, 5] - q_ref)  # q1 - q_ref1: tracked all along
    assert e.max() < 0.02, e.max()
