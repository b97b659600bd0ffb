"""Homing through ndod and ndoctl as processes: `ndoctl home` with progress, enable refused until then,
the calibration persisted in the state directory and read back at the next start, clear-faults."""

from __future__ import annotations

import json

from .support import Ndod, run, wait_until

SIM_BAND = """
homing:
  joints:
    - {method: band, band: [-0.3, 0.3]}
    - {method: band, band: [-1.9, -1.25]}
    - {method: band, band: [-0.3, 0.3]}
sim:
  power_up_turns: [1, -2, 2]
"""
SIM_STOPS = """
homing:
  joints:
    - {method: stop, direction: -1, angle: -0.5, speed: 0.5}
    - {method: absolute}
    - {method: stop, direction: 1, angle: 0.6, speed: 0.5, torque: 1.5}
sim:
  power_up_turns: [-1, 0, 1]
  hard_stops: [[-0.5, 0.5], null, [-0.6, 0.6]]
"""


def test_enable_waits_for_home_and_the_calibration_persists(tmp_path, capsys):
    state = tmp_path / "state"
    state.mkdir()
    d = Ndod(tmp_path, yaml=SIM_BAND, args=("--state-dir", str(state)))
    try:
        rc, out, _ = run(capsys, d.ctl("status"))
        assert rc == 0 and "NOT HOMED" in out
        rc, _, err = run(capsys, d.ctl("enable"))
        assert rc == 1 and "not homed in this motor power cycle: ndoctl home" in err, err
        rc, out, err = run(capsys, d.ctl("home"))
        assert rc == 0 and out.count(" yes ") == 3 and "band" in out, out + err
        f = state / "calibration-ndoarm-sim.json"
        wait_until(f.exists, f"{f.name} written", 10)
        saved = json.loads(f.read_text())
        assert [j["by"] for j in saved["joints"]] == ["band"] * 3 and saved["joints"][0]["at"]
        assert abs(saved["joints"][1]["offset"] + 2 * 2 * 3.141592653589793 / 9) < 1e-9  # turns -2
        assert run(capsys, d.ctl("enable"))[0] == 0
    finally:
        d.stop()
    d2 = Ndod(tmp_path, yaml=SIM_BAND, args=("--state-dir", str(state)))
    try:
        assert d2.status()["homing"]["all_homed"] is False  # a band joint is never trusted blindly
    finally:
        d2.stop()
    assert '"event": "calibration_loaded"' in (tmp_path / "ndod.log").read_text()


def test_home_moves_the_stop_joints_with_progress_and_ends_holding(tmp_path, capsys):
    d = Ndod(tmp_path, yaml=SIM_STOPS)
    try:
        rc, out, err = run(capsys, d.ctl("home"))
        assert rc == 0, out + err
        assert "homing yaw: moving to its stop" in out and "homing elbow: moving to its stop" in out
        assert "state HOLD" in out
        st = d.status()
        assert [j["homing_by"] for j in st["joints"]] == ["stop", "absolute", "stop"]
        assert abs(st["joints"][0]["q"] - (-0.5 + 0.05)) < 0.01  # backed off the stop
    finally:
        d.stop()


def test_clear_faults_clears_a_latched_motor_fault(tmp_path, capsys):
    d = Ndod(tmp_path, yaml="sim:\n  faults: {errors: [{joint: 2, time: 0.2, code: 12}]}\n")
    try:
        d.wait_status(lambda st: st["joints"][2]["fault"], "joint 2's fault", 20)
        rc, out, _ = run(capsys, d.ctl("status"))
        assert "coil over-temperature" in out
        rc, out, err = run(capsys, d.ctl("clear-faults"))
        assert rc == 0 and "clear sent to joints [2]: cleared" in out, out + err
        assert run(capsys, d.ctl("enable"))[0] == 0
    finally:
        d.stop()
