"""The daemon's sections on the config schema (safety, timing, streaming, homing): an absurd value is
refused naming its path and its bound, a typo at any depth naming the key and the allowed keys, and the
defaults taken from other sections (the motors' peak torque and temperatures, the homing torque) filled
in before the check."""

from __future__ import annotations

import math

import pytest

from ndoarm.config import ConfigError
from ndoarm.daemon import load_config
from ndoarm.daemon.homing_config import parse_homing
from ndoarm.daemon.safety_config import parse_safety
from ndoarm.daemon.streaming import StreamingConfig, parse_streaming
from ndoarm.daemon.timing import parse_timing

from .conftest import CONFIGS

PEAK = (18.0, 18.0, 7.0)


def _safety(d):
    return parse_safety(d, PEAK, default_temperatures=((65.0,) * 3, (80.0,) * 3))


def _refused(f, d, message):
    with pytest.raises(ConfigError, match=message):
        f(d)


@pytest.fixture(scope="module")
def joints():
    return load_config(CONFIGS / "platform.yaml").joints


def test_safety_bounds_and_typos_name_the_path_and_the_bound():
    _refused(_safety, {"velocity_limit": 1e9}, r"^safety\.velocity_limit: expected a number > 0 <= 100, got")
    _refused(_safety, {"velocity_limit": [6, 6, 1e9]}, r"^safety\.velocity_limit\[2\]: expected a number > 0")
    _refused(
        _safety, {"acceleration_limit": 1e6}, r"^safety\.acceleration_limit: expected a number > 0 <= 10000"
    )
    _refused(
        _safety, {"max_reply_age_s": 60}, r"^safety\.max_reply_age_s: expected a number > 0 <= 2, got 60"
    )
    _refused(
        _safety,
        {"tracking_error_limit": 100},
        r"^safety\.tracking_error_limit: expected .* <= 6\.28318530718",
    )
    _refused(
        _safety, {"stop_time_s": 3600}, r"^safety\.stop_time_s: expected a number >= 0\.01 <= 10, got 3600"
    )
    _refused(_safety, {"max_missed_replies": 0}, r"^safety\.max_missed_replies: expected an integer 1\.\.100")
    _refused(
        _safety, {"torque_limit": [1, 1, 9]}, r"^safety\.torque_limit\[2\]: 9 N m exceeds .* peak torque 7"
    )
    _refused(
        _safety, {"temperature_fault_c": -5}, r"^safety\.temperature_fault_c: expected a number >= 0 or inf"
    )
    _refused(
        _safety,
        {"postion_limits": [[-1, 1]] * 3},
        r"^safety\.postion_limits: unknown key \(allowed: acceleration_limit, .*position_limits, .*\)$",
    )
    with pytest.raises(ConfigError) as e:
        _safety({"fault_variants": ["a", "b", "c"]})  # from the motors, not a key
    assert "unknown key" in str(e.value) and "fault_variants" not in str(e.value).split("allowed:")[1]
    _refused(
        _safety,
        {"position_limits": [[0, 1], [1, 0], [0, 1]]},
        r"^safety\.position_limits\[1\]: expected min < max",
    )
    _refused(
        _safety,
        {"position_limits": [[0, 1], [0, 1], [0, 0.03]]},
        r"^safety\.position_limits\[2\]: \[0, 0\.03\] leaves no room inside limit_margin 0\.02 rad",
    )
    _refused(
        _safety, {"position_limits": [[0, 1]] * 2}, r"^safety\.position_limits: expected 3 \[min, max\] pairs"
    )


def test_safety_defaults_come_from_the_motors_and_the_word_inf_is_no_sensor():
    s = _safety(None)
    assert (
        s.torque_limit == PEAK and s.temperature_fault_c == (80.0,) * 3 and s.position_limits[0][1] == math.pi
    )
    s = _safety({"torque_limit": 5, "temperature_warning_c": "inf", "velocity_limit": [6, 6, 8]})
    assert s.torque_limit == (5.0,) * 3 and s.temperature_warning_c == (math.inf,) * 3
    assert s.velocity_limit == (6.0, 6.0, 8.0) and s.temperature_fault_c == (80.0,) * 3
    assert parse_safety({}, PEAK, fault_variants=("x", "y", "z")).fault_variants == ("x", "y", "z")


def test_timing_bounds_and_typos_name_the_path_and_the_bound():
    _refused(parse_timing, {"spin_s": 5}, r"^timing\.spin_s: expected a number >= 0 <= 0\.001, got 5$")
    _refused(
        parse_timing, {"replies_timeout_s": 0}, r"^timing\.replies_timeout_s: expected a number > 0 <= 60"
    )
    _refused(parse_timing, {"throttle": "yes"}, r"^timing\.throttle: expected true or false, got 'yes'")
    _refused(
        parse_timing,
        {"rt": {"sched_fifo_priority": 0}},
        r"^timing\.rt\.sched_fifo_priority: expected 1\.\.99 or null, got 0",
    )
    _refused(
        parse_timing,
        {"rt": {"cpu_affinity": []}},
        r"^timing\.rt\.cpu_affinity: expected a list of CPU numbers or null, got \[\]",
    )
    _refused(
        parse_timing,
        {"rt": {"cpu_affinity": [0, 4096]}},
        r"^timing\.rt\.cpu_affinity\[1\]: expected an integer 0\.\.1023",
    )
    _refused(
        parse_timing,
        {"rt": {"timer_slack_ns": 0}},
        r"^timing\.rt\.timer_slack_ns: expected an integer 1\.\.1000000, or null",
    )
    _refused(
        parse_timing,
        {"rt": {"mlockal": True}},
        r"^timing\.rt\.mlockal: unknown key \(allowed: cpu_affinity, gc_freeze, mlockall, required,"
        r" sched_fifo_priority, timer_slack_ns\)$",
    )
    t = parse_timing({"pacing": "replies", "rt": {"cpu_affinity": [0, 2], "timer_slack_ns": None}})
    assert t.pacing == "replies" and t.rt.cpu_affinity == (0, 2) and t.rt.timer_slack_ns is None
    assert parse_timing(None).rt.gc_freeze is True and parse_timing({}).rt.timer_slack_ns == 1


def test_streaming_bounds_and_typos_name_the_path_and_the_bound():
    _refused(
        parse_streaming,
        {"holdover_s": 100},
        r"^streaming\.holdover_s: expected a number >= 0\.002 <= 2, got 100$",
    )
    _refused(parse_streaming, {"max_step": 0}, r"^streaming\.max_step: expected a number > 0 <= 0\.5, got 0$")
    _refused(
        parse_streaming,
        {"bandwidth": "fast"},
        r"^streaming\.bandwidth: expected a number >= 1 <= 300, got 'fast'",
    )
    _refused(
        parse_streaming,
        {"holdover": 0.2},
        r"^streaming\.holdover: unknown key \(allowed: bandwidth, holdover_s, max_accel, max_interval_s,"
        r" max_step, stop_time_s\)$",
    )
    assert parse_streaming(None) == StreamingConfig() and parse_streaming({"max_accel": 20}).max_accel == 20.0


def test_homing_bounds_and_typos_name_the_path_and_the_bound(joints):
    def home(d):
        return parse_homing(d, joints, (18.0, 18.0, 1.5))

    _refused(
        home,
        {"joints": [{"method": "stop", "angle": 0, "speed": 50}, {}, {}]},
        r"^homing\.joints\[0\]\.speed: expected a number > 0 <= 2, got 50$",
    )
    _refused(
        home,
        {"power_cycle_gap_cycles": 10**9},
        r"^homing\.power_cycle_gap_cycles: expected an integer 4\.\.100000, got 1000000000$",
    )
    _refused(home, {"lead": 1}, r"^homing\.lead: expected a number >= 0\.001 <= 0\.15, got 1$")
    _refused(
        home,
        {"joints": [{}, {"direction": 2}, {}]},
        r"^homing\.joints\[1\]\.direction: expected 1 or -1, got 2$",
    )
    _refused(home, {"joints": [{}, {}]}, r"^homing\.joints: expected a list of 3 joints")
    _refused(
        home,
        {"joints": [{}, {"method": "band"}, {}]},
        r"^homing\.joints\[1\]\.band: missing \(expected \[min, max\]",
    )
    _refused(
        home,
        {"joints": [{}, {}, {"torque": 2}]},
        r"^homing\.joints\[2\]\.torque: 2 N m exceeds the joint's limit 1\.5$",
    )
    _refused(
        home,
        {"joints": [{"metod": "band"}, {}, {}]},
        r"^homing\.joints\[0\]\.metod: unknown key \(allowed: angle, backoff, band, direction, max_travel,"
        r" method, pose, speed, torque\)$",
    )
    _refused(
        home,
        {"stall_time": 1},
        r"^homing\.stall_time: unknown key \(allowed: joints, lead, power_cycle_gap_cycles, stall_time_s,"
        r" stall_velocity\)$",
    )
    h = home(
        {"joints": [{"method": "manual", "pose": 0.3}, {"method": "stop", "angle": -0.5, "direction": 1}, {}]}
    )
    assert h.joints[0].angle == 0.3 and h.joints[1].angle == -0.5 and h.joints[1].direction == 1.0
    assert [j.torque for j in h.joints] == [2.0, 2.0, 1.5]  # min(2, the joint's torque limit)
    assert [j.torque for j in home(None).joints] == [2.0, 2.0, 1.5]
    assert home({"joints": [{"method": "band", "band": [-0.3, 0.3]}, {}, {}]}).joints[0].band == (-0.3, 0.3)


def test_a_nested_typo_in_a_config_file_names_the_key(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(
        f"extends: {CONFIGS / 'platform.yaml'}\nsafety: {{postion_limits: [[-1, 1], [-1, 1], [-1, 1]]}}\n"
    )
    with pytest.raises(
        ConfigError, match=r"safety\.postion_limits: unknown key \(allowed: .*position_limits"
    ):
        load_config(p)
    p.write_text(f"extends: {CONFIGS / 'platform.yaml'}\nhoming: {{joints: [{{}}, {{tourque: 1}}, {{}}]}}\n")
    with pytest.raises(ConfigError, match=r"homing\.joints\[1\]\.tourque: unknown key \(allowed: .*torque\)"):
        load_config(p)
