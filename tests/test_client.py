"""ndoarm.client against ndod as a process (the embedded simulated arm): every request, trajectories
from arrays, telemetry rows, the daemon's refusals as ArmError with their codes."""

from __future__ import annotations

import numpy as np
import pytest

from ndoarm.client import Arm, ArmError

from .support import Ndod


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    d = Ndod(tmp_path_factory.mktemp("client"))
    yield d
    d.stop()


def test_operate_the_arm_from_code(daemon):
    with Arm(daemon.sock) as arm:
        assert arm.status()["state"] == "IDLE"
        with pytest.raises(ArmError) as e:
            arm.start("paper")
        assert e.value.code == "bad_state"
        arm.home()  # every joint absolute here: homed already, nothing moves
        arm.enable()
        t = np.linspace(0.0, 1.0, 11)
        q = np.stack([0.2 * np.sin(np.pi * t), -1.5 + 0.2 * t, 0.1 * t], axis=1)
        res = arm.load("wave", t, q)
        assert res["name"] == "wave" and res["samples"] > 1000
        assert any(x["name"] == "wave" for x in arm.trajectories())
        arm.start("wave")
        rows = []
        for row in arm.telemetry():
            rows.append(row)
            if len(rows) >= 200:
                break
        ks = [r["k"] for r in rows]
        assert ks == sorted(ks) and {"q1", "q_ref1", "tau1", "dhat1"} <= set(rows[0])
        st = arm.wait_state("HOLD", timeout=60)
        assert st["joints"][2]["q"] == pytest.approx(0.1, abs=0.01)
        arm.estop()
        assert arm.status()["state"] == "FAULT"
        arm.reset()
        assert arm.unload("wave")["unloaded"] == "wave"


def test_bad_arrays_are_refused_before_they_are_sent(daemon):
    with Arm(daemon.sock) as arm:
        with pytest.raises(ArmError, match="rows of 3 numbers"):
            arm.load("bad", [0, 1], [[0, 0], [1, 1]])
        with pytest.raises(ArmError, match="finite"):
            arm.load("bad", [0, float("nan")], [[0, 0, 0], [1, 1, 1]])


def test_no_daemon_is_an_arm_error(tmp_path):
    with pytest.raises(ArmError) as e:
        Arm(tmp_path / "none.sock").status()
    assert e.value.code == "no_daemon"
