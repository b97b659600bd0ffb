"""Faults injected into the running simulated arm through its bus (sim.inject_id, as the HIL suite does
over vcan): each ends in its named FAULT within 3 cycles with zero torque sent, and each recovers
through reset (+ home) without a restart. A motor power cycle mid-run also unhomes."""

from __future__ import annotations

import re

import pytest

from ndoarm.daemon import RequestError
from ndoarm.daemon.safety import State
from ndoarm.motor import EXIT_MOTOR_MODE
from ndoarm.sim.inject import OP_ERROR_FRAME, OP_FAULT, OP_POWER_CUT, OP_TEMPERATURE

from .support import BANDS, LSB, exited, inject_sim, tracking
from .support import inject as _inject

PASSIVE, BUS_OFF, RESTARTED, ACTIVE = 0, 1, 2, 4


def _faulted_within_3_cycles_with_zero_torque(r, n0: int, start: str, silent: bool = False) -> None:
    """``silent``: the injection silenced the motors; the cycle in flight then is answered by nobody, so
    the 3 cycles count from the first whose read found no reply. A power cut that lands between two
    joints' replies leaves the first joint one reply younger (ages [2, 3, 3]): the fault then names the
    first joint at the limit, which is as right, so a silent case takes either reply_timeout reason."""
    d = r.daemon
    r.wait(lambda d: d.state == State.FAULT, "the fault", timeout=60)
    between = silent and re.match(r"reply_timeout: joint \d missed \d+ replies in a row", d.fault_reason)
    assert d.fault_reason.startswith(start) or between, d.fault_reason
    k_inject = round(r.sim.last_inject_t / d.T) - 1  # the arm's clock runs one period ahead of the daemon's
    assert d.fault_k - k_inject - (1 if silent else 0) <= 3, (d.fault_k, k_inject)
    print(f"{start}: FAULT {d.fault_k - k_inject} cycles after the injection")
    frames = r.spy.wait_for(exited, "exit motor mode to every joint", n0)  # sent in the FAULT's cycle
    for cmd_id in (1, 2, 3):
        mine = [m for m in frames if m.arbitration_id == cmd_id]
        exits = [i for i, m in enumerate(mine) if bytes(m.data) == EXIT_MOTOR_MODE]
        assert (
            exits and abs(d.codec.motor.decode_command(cmd_id, bytes(mine[exits[0] - 1].data)).t_ff) < 0.005
        )


CASES = {
    "fault code": ((OP_FAULT, 0, 2.0), "motor_fault: joint 0 reports code 0x2 (over-current)", None),
    "temperature": (
        (OP_TEMPERATURE, 1, 85.0),
        "over_temperature: joint 1 at 85 degC",
        (OP_TEMPERATURE, 1, 40.0),
    ),
    "error-passive": (
        (OP_ERROR_FRAME, 0, PASSIVE),
        "bus_error: the bus went error-passive",
        (OP_ERROR_FRAME, 0, ACTIVE),
    ),
    "bus-off": (
        (OP_ERROR_FRAME, 0, BUS_OFF),
        "bus_error: the bus went bus-off",
        (OP_ERROR_FRAME, 0, RESTARTED),
    ),
    "power cut": ((OP_POWER_CUT, 0, 0.02), "reply_timeout: no motor answers", None),
}


@pytest.mark.parametrize("case", list(CASES))
def test_an_injected_fault_faults_within_3_cycles_and_recovers_without_a_restart(rig, case):
    inject, reason, undo = CASES[case]
    # a power cut silences the motors: each silent cycle lasts replies_timeout (wall time), so short there;
    # elsewhere the default, so that a starved simulated-arm thread cannot look like a silent arm
    r = rig(inject_sim(), **({"replies_timeout": 0.02} if case == "power cut" else {}))
    d = r.daemon
    tracking(r)
    r.wait_sim_time(d.t + 0.7)
    n0 = len(r.spy.frames)
    _inject(r, *inject)
    _faulted_within_3_cycles_with_zero_torque(r, n0, reason, silent=case == "power cut")
    with pytest.raises(RequestError):
        d.enable()
    if undo is not None:
        _inject(r, *undo)
    if case == "fault code":
        r.wait_sim_time(d.t + 0.01)
        assert d.clear_faults()["sent"] == [0]
    r.wait(
        lambda d: d.ages == [0, 0, 0] and d.bus.state == "error-active" and not any(d.feedback.faults),
        "a healthy arm",
        60,
    )
    r.wait_sim_time(d.t + 0.01)
    d.reset()
    d.enable()
    assert d.state == State.HOLD


def test_a_power_cycle_mid_run_faults_unhomes_and_home_recovers_the_angles(rig):
    r = rig(inject_sim(power_up_turns=(1, -2, 2)), replies_timeout=0.02, homing=BANDS)
    d = r.daemon
    d.home()
    tracking(r)
    r.wait_sim_time(d.t + 0.5)
    n0 = len(r.spy.frames)
    _inject(r, OP_POWER_CUT, 0, 0.1)
    _faulted_within_3_cycles_with_zero_torque(r, n0, "reply_timeout: no motor answers", silent=True)
    r.wait(lambda d: d.ages == [0, 0, 0] and not d.cal.joints[0].homed, "answers, unhomed", 60)
    assert not d.status()["homing"]["all_homed"] and "motor power cycle" in d.cal.events[-1]
    assert r.sim.turns != (1, -2, 2)  # the encoders came back with other zeros
    d.reset()
    with pytest.raises(RequestError, match="not homed"):
        d.enable()
    r.wait_sim_time(d.t + 0.3)  # the arm came to rest, hanging
    d.home()
    err = [abs(d.feedback.q[i] - r.sim.plant.q[i]) for i in range(3)]
    assert max(err) <= LSB + 1e-3 * max(abs(v) for v in r.sim.plant.qd), err
    d.enable()
    assert d.state == State.HOLD
