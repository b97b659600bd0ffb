"""A trajectory never ends moving (issue 13): the paper trajectory ended at 15.4 s with qd_ref jumping
from -0.84 rad/s to 0 in one cycle; a user file ending at -0.8 rad/s loaded without a word."""

from __future__ import annotations

import numpy as np
import pytest

from ndoarm.daemon import load_config
from ndoarm.daemon.plans import TrajectoryStore
from ndoarm.trajectory import Sinusoid, TrajectoryError, Waypoints, sample_sinusoid, with_stop

from .conftest import CONFIGS

CFG = load_config(CONFIGS / "platform.yaml")
NOMINAL = CFG.arm.scaled(CFG.controller.hbar)


def _store(end: str = "stop") -> TrajectoryStore:
    return TrajectoryStore(CFG.safety, NOMINAL, 1e-3, end=end)


def test_the_paper_trajectory_gets_a_smooth_stop_within_the_limits():
    tr = sample_sinusoid("paper", Sinusoid(), 10.0, 1e-3)
    assert abs(tr.qd[-1, 0]) > 0.8  # cos(10): it ends moving
    st, t_stop = with_stop(tr, CFG.safety)
    assert t_stop >= CFG.safety.stop_time_s
    assert np.all(st.qd[-1] == 0.0) and np.all(st.qdd[-1] == 0.0)
    assert np.array_equal(st.q[: tr.n], tr.q)  # the trajectory itself is untouched
    for j in range(3):
        assert np.abs(st.qdd[:, j]).max() <= CFG.safety.acceleration_limit[j]
        assert np.abs(st.qd[:, j]).max() <= CFG.safety.velocity_limit[j]
    # no step anywhere: continuous velocity and acceleration at the seam
    assert np.abs(np.diff(st.qd, axis=0)).max() < 0.01 and np.abs(np.diff(st.qdd, axis=0)).max() < 0.1
    res = _store().add(tr)
    assert res["stop_appended_s"] == pytest.approx(t_stop) and res["duration_s"] == pytest.approx(10.0)
    assert res["samples"] == st.n


def test_a_file_ending_at_rest_is_left_alone_and_one_ending_moving_is_stopped_or_refused():
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[0.0, -1.2, 0.0], [0.2, -1.0, 0.1], [0.4, -0.8, 0.2]])
    zero = np.zeros((3, 3))
    rest = Waypoints(t, q, qd=zero, qdd=zero)  # quintic Hermite through rest at every waypoint
    assert _store().load("rest", rest)["stop_appended_s"] == 0.0
    poses = Waypoints(t, q)  # poses: the spline ends at rest with zero acceleration (trajectory/spline.py)
    assert _store().load("poses", poses)["stop_appended_s"] == 0.0
    moving = Waypoints(t, q, qd=np.array([[0.0] * 3, [0.2] * 3, [-0.8, 0.2, 0.1]]))
    res = _store().load("moving", moving)
    assert res["stop_appended_s"] > 0
    with pytest.raises(TrajectoryError, match=r"moving: ends moving \(qd = \[-0.8, 0.2, 0.1\] rad/s"):
        _store(end="refuse").load("moving", moving)


def test_trajectories_end_is_configurable():
    from ndoarm.config import ConfigError, load
    from ndoarm.daemon.config import TrajectoriesConfig

    assert load(TrajectoriesConfig, {"end": "refuse"}, "trajectories").end == "refuse"
    with pytest.raises(ConfigError, match=r"trajectories\.end: expected one of stop, refuse"):
        load(TrajectoriesConfig, {"end": "halt"}, "trajectories")


def test_no_torque_jump_at_the_end_of_the_paper_trajectory():
    from ndoarm.daemon.safety import State
    from ndoarm.sim.config import SimConfig
    from ndoarm.telemetry import COLUMNS

    from .support import Rig

    r = Rig(SimConfig(pace="lockstep", q0=(0.0, 0.0, 0.0))).start()
    try:
        d = r.daemon
        first = d.ring.count
        d.enable()
        d.start("paper")
        r.wait(lambda d: d.state == State.RUNNING, "running")
        r.wait(lambda d: d.state == State.HOLD, "the end of the trajectory", timeout=300)
        r.wait_sim_time(d.t + 0.5)
        rows, _, _ = d.ring.read(first)
        # the validated plan (approach, trajectory, appended stop) passed the governor unchanged
        assert d.governor.shaped == 0 and d.governor.braked == 0, (d.governor.shaped, d.governor.braked)
    finally:
        r.close()
    state = rows[:, COLUMNS.index("state")]
    tau = rows[:, COLUMNS.index("tau1") : COLUMNS.index("tau3") + 1]
    qd_ref = rows[:, COLUMNS.index("qd_ref1") : COLUMNS.index("qd_ref3") + 1]
    run = np.flatnonzero(state == int(State.RUNNING))
    end = run[-1]
    steady = slice(run[0] + 2000, end - 600)  # past the approach, before the stop
    running_peak = np.abs(np.diff(tau[steady], axis=0)).max(axis=0)
    around_end = np.abs(np.diff(tau[end - 600 : end + 400], axis=0)).max(axis=0)
    # the torque's cycle-to-cycle change is quantization noise of ~0.2 N m while running; the end used
    # to add a step of 0.78 / 1.56 N m on top of it (CHOSEN margin for the noise of a shorter window: 25 %)
    assert np.all(around_end <= 1.25 * running_peak), (around_end, running_peak)
    assert np.abs(np.diff(qd_ref[end - 600 : end + 400], axis=0)).max() < 0.01  # no velocity step
    assert np.all(np.abs(qd_ref[end + 1 :]) == 0.0)


def _dense(decimals: int) -> Waypoints:
    t = np.round(np.arange(0, 5.0001, 0.001), 6)
    q = np.stack([0.3 * np.sin(2 * t), -1.2 + 0.2 * np.sin(t), 0.1 * np.sin(3 * t)], axis=1)
    return Waypoints(t, np.round(q, decimals))


@pytest.mark.parametrize("decimals", [6, 4])
def test_a_dense_csv_gets_derivatives_from_its_data_not_from_its_rounding(decimals):
    """A 1 kHz file made the clamped spline invent ~2000 rad/s^2 at its start (and the approach swing to
    thousands of rad); rounded to 4 decimals, plain interpolation differentiates the rounding."""
    from ndoarm.trajectory import sample_waypoints

    s = sample_waypoints("dense", _dense(decimals), 1e-3)
    ts = np.arange(s.n) * 1e-3
    true_qd = np.stack([0.6 * np.cos(2 * ts), 0.2 * np.cos(ts), 0.3 * np.cos(3 * ts)], axis=1)
    true_qdd = np.stack([-1.2 * np.sin(2 * ts), -0.2 * np.sin(ts), -0.9 * np.sin(3 * ts)], axis=1)
    assert np.abs(s.qd - true_qd).max() < 0.01
    assert np.abs(s.qdd - true_qdd).max() < 2.0  # the fit's end effects; was ~2000 (6 decimals) / ~400 (4)
    assert np.abs(s.q - _dense(decimals).q[: s.n]).max() < 1e-3
    res = _store().load("dense", _dense(decimals))  # loads, with a stop appended at its end
    assert res["stop_appended_s"] > 0


def test_a_validation_error_names_the_files_row():
    t = np.array([0.0, 1.0, 1.2, 2.2])
    q = np.array([[0.0, -1.2, 0.0], [0.0, -1.2, 0.0], [0.0, 1.3, 0.0], [0.0, 1.3, 0.0]])
    with pytest.raises(
        TrajectoryError, match=r"t=0\.9\d\d s joint 2: velocity .* \(between waypoint rows 1 and 2\)"
    ):
        _store().load("steep", Waypoints(t, q))
