"""The pure safety checks one by one (safety.py, daemon/feedback.py): each limit of docs/safety.md gives
its named reason at the limit and none just inside it."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from ndoarm.daemon.feedback import JointFeedback
from ndoarm.daemon.safety import Safety
from ndoarm.daemon.safety_config import SafetyConfig

from .support import SAFETY_CFG as CFG
from .support import feed_replies as _feed
from .support import joint_reply as _reply

Z = (0.0, 0.0, 0.0)


def _fb(cfg: SafetyConfig = CFG) -> tuple[Safety, list, list, list]:
    return Safety(cfg, 1e-3), [0, 0, 0], [0, 0, 0], [True, True, True]


@pytest.mark.parametrize(
    ("q", "qd", "ages", "wall", "faults", "enabled", "reason"),
    [
        (Z, Z, [0, 3, 0], None, [0, 0, 0], [True] * 3, "reply_timeout: joint 1 missed 3"),
        (
            Z,
            Z,
            [0, 0, 0],
            [0.0, 0.0, 0.101],
            [0, 0, 0],
            [True] * 3,
            "reply_timeout: joint 2 last reply 101.0 ms",
        ),
        (Z, Z, [0, 0, 0], None, [0, 0x2, 0], [True] * 3, "motor_fault: joint 1 reports code 0x2"),
        (Z, Z, [0, 0, 0], None, [0, 0, 0], [True, False, True], "motor_disabled: joint 1"),
        ((0.0, math.nan, 0.0), Z, [0, 0, 0], None, [0, 0, 0], [True] * 3, "nonfinite_feedback"),
        ((3.01, 0.0, 0.0), Z, [0, 0, 0], None, [0, 0, 0], [True] * 3, "position_limit: joint 0 at 3.0100"),
        (Z, (0.0, 0.0, -10.5), [0, 0, 0], None, [0, 0, 0], [True] * 3, "velocity_limit: joint 2 at -10.500"),
    ],
)
def test_each_feedback_check_names_its_reason(q, qd, ages, wall, faults, enabled, reason):
    s = Safety(CFG, 1e-3)
    assert s.check_feedback(q, qd, ages, wall, faults, enabled, True).startswith(reason)
    assert s.check_feedback(Z, Z, [2, 2, 2], [0.1] * 3, [0, 0, 0], [True] * 3, True) is None  # just inside


def test_tracking_and_hold_errors_and_nonfinite_commands():
    s = Safety(CFG, 1e-3)
    assert s.check_command(Z, (0.0, 0.31, 0.0), Z, True).startswith("tracking_error: joint 1 off by -0.3100")
    assert s.check_command(Z, (0.0, 0.29, 0.0), Z, True) is None
    assert s.check_command(Z, (0.0, 0.0, 0.21), Z, False).startswith("hold_error: joint 2 off by -0.2100")
    assert s.check_command(Z, (0.0, 0.0, 0.19), Z, False) is None
    assert s.check_command(Z, Z, (math.inf, 0.0, 0.0), False).startswith("nonfinite_torque")
    assert s.check_command(Z, (math.nan, 0.0, 0.0), Z, False).startswith("nonfinite_reference")


def test_the_clamp_counts_and_a_joint_held_at_its_limit_faults_after_max_saturated_s():
    s = Safety(replace(CFG, max_saturated_s=0.01), 1e-3)
    for _ in range(10):
        assert s.clamp((0.0, 0.0, 9.0)) == (0.0, 0.0, 7.0)
        assert s.check_saturation() is None
    s.clamp((0.0, 0.0, -9.0))
    assert s.check_saturation().startswith("torque_saturated: joint 2 at its 7 N m limit for 11 cycles")
    s.clamp((0.0, 0.0, 6.9))  # one cycle inside the limit resets the count
    assert s.check_saturation() is None and s.counters.clamped == [0, 0, 11]


def test_consecutive_replies_must_be_physically_consistent():
    fb = JointFeedback(CFG, 1e-3)
    assert _feed(fb, 0, Z, Z) is None
    assert _feed(fb, 1, (0.001, 0.0, 0.0), (1.0, 0.0, 0.0)) is None  # 1 rad/s gained in 1 ms: 1000 rad/s^2
    # velocity: at most 5000 * 1e-3 + 0.5 = 5.5 rad/s per cycle
    why = _feed(fb, 2, (0.003, 0.0, 0.0), (7.0, 0.0, 0.0))
    assert why.startswith("implausible_feedback: joint 0 velocity +1.000 -> +7.000 rad/s in 1 ms")
    fb = JointFeedback(CFG, 1e-3)
    _feed(fb, 0, (2.95, 0.0, 0.0), Z)
    why = _feed(fb, 1, (-2.95, 0.0, 0.0), Z)  # a wrapped reading inside [-3, 3]
    assert why.startswith("implausible_feedback: joint 0 position +2.9500 -> -2.9500 rad in 1 ms")
    # after a missed reply the bound grows with dt
    fb = JointFeedback(CFG, 1e-3)
    _feed(fb, 0, Z, (0.0, 5.0, 0.0))
    assert _feed(fb, 3, (0.0, 0.015, 0.0), (0.0, 5.0, 0.0)) is None


def test_a_reply_stamped_before_the_last_command_is_not_fresh():
    fb = JointFeedback(CFG, 1e-3)
    _feed(fb, 0, Z, Z)
    assert fb.ages == [0, 0, 0] and fb.all_fresh
    _feed(fb, 1, Z, Z, stamp=0.2)  # received before cycle 1's commands went out (at 0.5)
    assert fb.ages == [1, 1, 1] and not fb.all_fresh and fb.counters.stale_replies == 3
    fb.commanded(2.0, 1)
    fb.on_reply(_reply(0, 0.0, 0.0), 2.1, 2.1)
    fb.end_read(2, True)  # the drain hit its budget: nothing it read is trusted
    assert fb.ages == [2, 2, 2] and fb.counters.truncated_drains == 1


def test_motor_fault_codes_are_named_from_the_motor_table():
    from ndoarm.motor.faults import FAULT_NAMES, FAULT_SOURCES, fault_name

    s = Safety(replace(CFG, fault_variants=("cubemars8", "damiao8", "katz6")), 1e-3)
    why = s.check_feedback(Z, Z, [0, 0, 0], None, [2, 0, 0], [True] * 3, True)
    assert why == "motor_fault: joint 0 reports code 0x2 (over-current)"
    why = s.check_feedback(Z, Z, [0, 0, 0], None, [0, 0xB, 0], [True] * 3, True)
    assert why == "motor_fault: joint 1 reports code 0xb (MOS over-temperature)"
    assert s.check_enable(Z, [0, 0, 0], [0, 0xD, 0], [True] * 3).endswith("(communication loss)")
    assert fault_name("katz6", 3) == "unknown fault 0x3" and fault_name("damiao8", 0) == "none"
    assert set(FAULT_NAMES) == set(FAULT_SOURCES)


def test_temperature_warns_then_faults_before_the_firmware_trips():
    cfg = replace(CFG, temperature_warning_c=(65.0, 65.0, 65.0), temperature_fault_c=(80.0, 80.0, 80.0))
    s = Safety(cfg, 1e-3)
    hot = [30.0, 70.0, 30.0]
    assert s.temperature_warnings(hot) == (1,)
    assert s.check_feedback(Z, Z, [0, 0, 0], None, [0, 0, 0], [True] * 3, True, hot) is None
    why = s.check_feedback(Z, Z, [0, 0, 0], None, [0, 0, 0], [True] * 3, True, [30.0, 30.0, 80.0])
    assert why.startswith("over_temperature: joint 2 at 80 degC (limit 80 degC")
    assert s.check_enable(Z, [0, 0, 0], [0, 0, 0], [True] * 3, [81.0, 30.0, 30.0]).startswith(
        "joint 0 at 81 degC"
    )


def test_the_platform_config_takes_the_motor_tables_temperature_limits():
    from ndoarm.daemon import load_config

    from .conftest import CONFIGS

    c = load_config(CONFIGS / "platform.yaml").safety
    assert c.temperature_fault_c == (80.0, 80.0, 80.0) and c.fault_variants[0] == "cubemars8"


def test_every_motor_silent_at_once_is_named_as_such():
    s = Safety(CFG, 1e-3)
    why = s.check_feedback(Z, Z, [3, 4, 3], None, [0, 0, 0], [True] * 3, True)
    assert why.startswith("reply_timeout: no motor answers (every one silent for 3 cycles: power cut?")
    assert s.check_feedback(Z, Z, [3, 0, 3], None, [0, 0, 0], [True] * 3, True).startswith(
        "reply_timeout: joint 0"
    )
