"""The arm, model_error, joints, bus, sim, telemetry.live and scenario sections on the declared schema
(config/schema.py): each bound family refused naming the key path and the bound, a typo at any depth
refused naming the key and the allowed ones, and each section's dataclass building the value the code uses."""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from typing import Any

import pytest

from ndoarm.config import ConfigError, load, load_yaml
from ndoarm.control.params import ArmSection, parse_arm, parse_hbar
from ndoarm.motor.joints import JointEntry, joints_of, parse_joints
from ndoarm.offline.scenario import ScenarioConfig, parse_scenario
from ndoarm.sim.config import BusConfig, PowerCut, SimConfig, parse_bus, parse_sim
from ndoarm.telemetry.live import LiveConfig, parse_live

from .conftest import CONFIGS

ARM = {"link_masses": [1, 1, 1], "link_lengths": [0.1, 0.2, 0.2], "yaw_inertia": 0.01}
OK_JOINTS = [{"motor": "ak80-9", "can_id": i, "reply_id": 0x10 + i} for i in (1, 2, 3)]
TRAJ = {"trajectory": {"kind": "sinusoid"}}


def _refused(fn: Callable[[Any], Any], d: Any, where: str, words: str) -> None:
    """``fn(d)`` raises a ConfigError whose message starts with ``where: words``."""
    with pytest.raises(ConfigError, match="^" + re.escape(f"{where}: {words}")):
        fn(d)


# --- arm, model_error ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("over", "where", "words"),
    [
        ({"link_masses": [1, 1e9, 1]}, "link_masses[1]", "expected a number >= 0 <= 1000, got 1000000000.0"),
        ({"link_masses": 1e9}, "link_masses", "expected a number >= 0 <= 1000, got 1000000000.0"),
        ({"link_masses": [1, 1, math.inf]}, "link_masses[2]", "expected a number >= 0 <= 1000, got inf"),
        ({"link_lengths": [1, -1, 1]}, "link_lengths[1]", "expected a number >= 0 <= 10, got -1"),
        ({"yaw_inertia": 1e3}, "yaw_inertia", "expected a number >= 0 <= 100, got 1000"),
        ({"gravity": 98.1}, "gravity", "expected a number >= 0 <= 30, got 98.1"),
        ({"rotor_inertia": [0, 0, -1]}, "rotor_inertia[2]", "expected a number >= 0 <= 100, got -1"),
        ({"payload_mass": 2000}, "payload_mass", "expected a number >= 0 <= 1000, got 2000"),
        ({"friction": {"viscous": [0, 1e4, 0]}}, "friction.viscous[1]", "expected a number >= 0 <= 1000"),
        (
            {"friction": {"coulomb": "x"}},
            "friction.coulomb",
            "expected 3 numbers >= 0 <= 1000 (one per joint)",
        ),
        ({"link_masses": [1, 1, 0]}, "arm", "ArmParams: link 3 needs a positive mass"),
    ],
)
def test_arm_bounds_name_the_key_and_the_bound(over: dict, where: str, words: str) -> None:
    _refused(parse_arm, {**ARM, **over}, where if where == "arm" else f"arm.{where}", words)


def test_arm_typos_are_refused_at_every_depth() -> None:
    nested = {**ARM, "friction": {"coulomb_": 1}}
    _refused(
        parse_arm,
        nested,
        "arm.friction.coulomb_",
        "unknown key (allowed: coulomb, static_ratio, stribeck_velocity, viscous)",
    )
    _refused(
        parse_arm,
        {**ARM, "mass": 1},
        "arm.mass",
        "unknown key (allowed: compliance, friction, gravity, link_lengths",
    )
    _refused(parse_arm, {"link_masses": 1}, "arm.link_lengths", "missing (expected 3 numbers >= 0 <= 10")
    _refused(parse_hbar, {"hbar": 0}, "model_error.hbar", "expected a number >= 0.1 <= 2, got 0")
    _refused(parse_hbar, {"hbar": 2.5}, "model_error.hbar", "expected a number >= 0.1 <= 2, got 2.5")
    _refused(parse_hbar, {"hbr": 1}, "model_error.hbr", "unknown key (allowed: hbar, note)")


def test_arm_section_builds_the_arm_params() -> None:
    d = load_yaml(CONFIGS / "platform.yaml")["arm"]
    sec = load(ArmSection, d, "arm")
    assert sec.note.startswith("Physical")
    p = sec.params()
    assert p == parse_arm(d)
    assert p.coulomb == tuple(d["friction"]["coulomb"]) and p.gravity == 9.81
    assert parse_arm({**ARM, "friction": {"viscous": 0.1}}).viscous == (0.1, 0.1, 0.1)
    assert parse_hbar(None) == 0.98 and parse_hbar({"hbar": 1.0, "note": "exact"}) == 1.0


# --- joints ----------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("i", "over", "where", "words"),
    [
        (0, {"can_id": 0}, "can_id", "expected an integer 1..2047 (0x1..0x7ff), got 0"),
        (1, {"can_id": 0x300}, "can_id", "a ak80-9 reports its id in 8 bits: expected 1..255, got 768"),
        (2, {"reply_id": 0x800}, "reply_id", "expected an integer 0..2047 (0x0..0x7ff), got 2048"),
        (0, {"gear_ratio": 0}, "gear_ratio", "expected a number > 0 <= 1000, got 0"),
        (0, {"gear_ratio": 1e4}, "gear_ratio", "expected a number > 0 <= 1000, got 10000.0"),
        (
            1,
            {"zero_offset": 90},
            "zero_offset",
            "expected a number >= -6.28318530718 <= 6.28318530718, got 90",
        ),
        (1, {"direction": True}, "direction", "expected 1 or -1, got True"),
        (2, {"name": "the elbow"}, "name", "expected an identifier (letters, digits, _), got 'the elbow'"),
        (2, {"motor": "AK80-9"}, "motor", "expected one of ak80-9, "),
        (2, {"can": 3}, "can", "unknown key (allowed: can_id, direction, gear_ratio, motor, name, reply_id"),
    ],
)
def test_joint_bounds_name_the_key_and_the_bound(i: int, over: dict, where: str, words: str) -> None:
    d = [dict(j) for j in OK_JOINTS]
    d[i].update(over)
    _refused(parse_joints, d, f"joints[{i}].{where}", words)


def test_joint_entries_build_the_joint_maps_with_the_motor_defaults() -> None:
    d = [
        {"motor": "ak80-9", "can_id": 1},
        {"motor": "ak80-9", "can_id": 2, "name": "shoulder"},
        {"motor": "dm-j4310", "can_id": 3, "direction": -1},
    ]
    a, b, c = (load(JointEntry, j, f"joints[{i}]") for i, j in enumerate(d))
    js = joints_of((a, b, c))
    assert [j.name for j in js] == ["j1", "shoulder", "j3"]
    assert [j.reply_id for j in js] == [0, 0, 0x13]  # damiao8: can_id + 0x10; the others answer on 0
    assert js[2].direction == -1.0 and js[2].motor.name == "dm-j4310"
    assert js == parse_joints(d)
    _refused(parse_joints, [*OK_JOINTS[:2], {**OK_JOINTS[2], "name": "j1"}], "joints", "joint names must be")
    _refused(parse_joints, None, "joints", "expected a list of 3 joints, got None")
    _refused(parse_joints, [*OK_JOINTS[:2], None], "joints[2].motor", "missing (expected one of ak80-9")


# --- bus, sim --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("d", "where", "words"),
    [
        ({"bitrate": 5e7}, "bitrate", "expected a number >= 10000 <= 1000000, got 50000000.0"),
        ({"bitrate": 5000}, "bitrate", "expected a number >= 10000 <= 1000000, got 5000"),
        ({"fast_path": "yes"}, "fast_path", "expected true or false, got 'yes'"),
        ({"interface": ""}, "interface", "expected a python-can interface name, got ''"),
        ({"dbc": 3}, "dbc", "expected a string of at most 4096 characters, or null, got 3"),
        ({"chanel": "x"}, "chanel", "unknown key (allowed: bitrate, channel, dbc, fast_path, interface)"),
    ],
)
def test_bus_bounds(d: dict, where: str, words: str) -> None:
    _refused(parse_bus, d, f"bus.{where}", words)


ONE_TURN = "expected a number >= -6.28318530718 <= 6.28318530718"
TURNS = "expected 3 integers -8..8 (turns of the rotor encoder) or random"
STEP = {"kind": "step", "joint": 0, "torque": 1}


@pytest.mark.parametrize(
    ("d", "where", "words"),
    [
        ({"period_s": 1.0}, "period_s", "expected a number >= 1e-05 <= 0.1, got 1.0"),
        ({"plant_rate_hz": 1e7}, "plant_rate_hz", "expected a number >= 1000 <= 1000000, got 10000000.0"),
        ({"command_timeout_s": 60}, "command_timeout_s", "expected a number >= 0 <= 10, got 60"),
        ({"temperature": 300}, "temperature", "expected a number >= -40 <= 200, got 300"),
        ({"q0": [0, 10, 0]}, "q0[1]", f"{ONE_TURN}, got 10"),
        ({"lockstep_idle_advance_s": 0}, "lockstep_idle_advance_s", "expected a number >= 0.01 <= 3600"),
        ({"seed": 1.5}, "seed", "expected an integer 0..4294967295, got 1.5"),
        ({"inject_id": 0x7FF}, "inject_id", "expected an extended CAN id 0x800..0x1fffffff, got 2047"),
        ({"power_up_turns": [0, 9, 0]}, "power_up_turns[1]", "expected an integer -8..8, got 9"),
        ({"power_up_turns": "any"}, "power_up_turns", f"{TURNS}, got 'any'"),
        ({"hard_stops": [[0.5, -0.5], None, None]}, "hard_stops[0]", "expected min < max, got [0.5, -0.5]"),
        ({"hard_stops": [[0, 1], None]}, "hard_stops", "expected 3 [min, max] pairs (null for none)"),
        ({"hard_stops": [None, None, [0, "x"]]}, "hard_stops[2][1]", "expected a number or inf, got 'x'"),
        ({"embedded": 1}, "embedded", "expected true or false, got 1"),
        ({"disturbances": [{**STEP, "kind": "ramp"}]}, "disturbances[0].kind", "expected one of step, sine"),
        ({"disturbances": [{**STEP, "torque": 1e4}]}, "disturbances[0].torque", "expected a number >= -1000"),
        ({"disturbances": [{**STEP, "kind": "sine"}]}, "disturbances[0].frequency_hz", "a sine needs a"),
        ({"disturbances": [{**STEP, "kind": "impulse"}]}, "disturbances[0].duration", "an impulse needs a"),
        ({"disturbances": [{"kind": "step", "joint": 0}]}, "disturbances[0].torque", "missing (expected a"),
        ({"disturbances": [{**STEP, "phase": 7}]}, "disturbances[0].phase", f"{ONE_TURN}, got 7"),
        (
            {"faults": {"drop_probability": [0, 1.5, 0]}},
            "faults.drop_probability[1]",
            "expected a number >= 0 <= 1",
        ),
        ({"faults": {"reply_delay_s": 2}}, "faults.reply_delay_s", "expected a number >= 0 <= 1, got 2"),
        (
            {"faults": {"drop_bursts": [{"joint": 0, "count": 0}]}},
            "faults.drop_bursts[0].count",
            "expected an integer 1..1000000, got 0",
        ),
        (
            {"faults": {"malformed": [{"joint": 0, "time": -1}]}},
            "faults.malformed[0].time",
            "expected a number >= 0 <= 1000000, got -1",
        ),
        (
            {"faults": {"errors": [{"joint": 0, "code": 0}]}},
            "faults.errors[0].code",
            "expected an error code 1..15, got 0",
        ),
        (
            {"faults": {"power_cuts": [{"time": 1, "duration": 0}]}},
            "faults.power_cuts[0].duration",
            "expected a number > 0",
        ),
        (
            {"faults": {"silent": [{"joint": 3}]}},
            "faults.silent[0].joint",
            "expected a joint index 0, 1 or 2, got 3",
        ),
    ],
)
def test_sim_bounds(d: dict, where: str, words: str) -> None:
    _refused(parse_sim, d, f"sim.{where}", words)


@pytest.mark.parametrize(
    ("d", "where", "words"),
    [
        (
            {"silent": [{"joint": 0, "time": 1, "count": 2}]},
            "silent[0].count",
            "unknown key (allowed: joint, time)",
        ),
        (
            {"errors": [{"joint": 0, "count": 2}]},
            "errors[0].count",
            "unknown key (allowed: code, joint, time)",
        ),
        (
            {"drop_bursts": [{"joint": 0, "code": 2}]},
            "drop_bursts[0].code",
            "unknown key (allowed: count, joint, time)",
        ),
        (
            {"power_cuts": [{"time": 1, "duration": 1, "joint": 0}]},
            "power_cuts[0].joint",
            "unknown key (allowed: duration, time)",
        ),
        (
            {"silence": []},
            "silence",
            "unknown key (allowed: drop_bursts, drop_probability, errors, malformed",
        ),
    ],
)
def test_sim_typos_are_refused_at_every_depth(d: dict, where: str, words: str) -> None:
    _refused(parse_sim, {"faults": d}, f"sim.faults.{where}", words)
    _refused(
        parse_sim,
        {"fault": {}},
        "sim.fault",
        "unknown key (allowed: command_timeout_s, disturbances, embedded",
    )


def test_sim_section_builds_what_the_arm_uses() -> None:
    faults = {
        "power_cuts": [{"time": 1, "duration": 0.1}],
        "drop_bursts": [{"joint": 1, "count": 3}],
        "errors": [{"joint": 2, "time": 0.5}],
    }
    stops = [[-0.5, 0.5], None, [-0.6, ".inf"]]
    s = parse_sim({"embedded": True, "power_up_turns": [1, -2, 2], "hard_stops": stops, "faults": faults})
    assert s.embedded and s.power_up_turns == (1, -2, 2)
    assert s.hard_stops == ((-0.5, 0.5), (-math.inf, math.inf), (-0.6, math.inf))
    assert [(t0, dt) for t0, dt in s.faults.power_cuts] == [(1.0, 0.1)]  # a PowerCut iterates as the pair
    assert tuple(PowerCut(2.0, 0.5)) == (2.0, 0.5)
    assert s.faults.drop_bursts[0].count == 3 and s.faults.drop_bursts[0].time == 0.0
    assert s.faults.errors[0].code == 1  # the default code
    assert parse_sim({"power_up_turns": "random"}).power_up_turns == "random"
    assert parse_sim(None) == SimConfig() and parse_bus(None) == BusConfig()
    assert parse_sim({"lockstep_idle_advance_s": None}).lockstep_idle_advance_s is None
    assert load(SimConfig, load_yaml(CONFIGS / "sim.yaml")["sim"], "sim").embedded is True


# --- telemetry.live --------------------------------------------------------------------------------

PJ = "telemetry.live.plotjuggler"


@pytest.mark.parametrize(
    ("d", "where", "words"),
    [
        ({"port": 70000}, "port", "expected a UDP port 1..65535, got 70000"),
        ({"port": True}, "port", "expected a UDP port 1..65535, got True"),
        ({"rate_hz": 0.5}, "rate_hz", "expected a number >= 1 <= 1000, got 0.5"),
        ({"host": "localhost"}, "host", "expected an IP address (not a name), got 'localhost'"),
        ({"host": "::2"}, "host", "::2 is not loopback: set allow_remote: true"),
        ({"allow_remote": "yes"}, "allow_remote", "expected true or false, got 'yes'"),
        ({"hots": "::1"}, "hots", "unknown key (allowed: allow_remote, host, port, rate_hz)"),
    ],
)
def test_live_bounds_and_typos(d: dict, where: str, words: str) -> None:
    _refused(parse_live, {"plotjuggler": d}, f"{PJ}.{where}", words)


def test_live_section_builds_the_stream_config() -> None:
    _refused(
        parse_live, {"plotjugler": {}}, "telemetry.live.plotjugler", "unknown key (allowed: plotjuggler)"
    )
    assert parse_live({"plotjuggler": {"host": "::1", "rate_hz": 50}}).rate_hz == 50.0
    assert load(LiveConfig, None).plotjuggler is None and parse_live({"plotjuggler": None}) is None


# --- scenario --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("over", "where", "words"),
    [
        ({"duration": 0.1}, "duration", "expected a number >= 0.5 <= 3600, got 0.1"),
        ({"hold_s": 100}, "hold_s", "expected a number >= 2.5 <= 60, got 100"),
        ({"continuous_dt": 0}, "continuous_dt", "expected a number > 0 <= 0.0001, got 0"),
        ({"continuous_coarsen": 9}, "continuous_coarsen", "expected a whole number 1..8, got 9"),
        ({"plant_rate_hz": 500}, "plant_rate_hz", "expected a number >= 1000 <= 1000000, got 500"),
        ({"q0": [0, 0, -7]}, "q0[2]", f"{ONE_TURN}, got -7"),
        ({"clean_step": {"time": 0.5}}, "clean_step.time", "expected a number >= 1 <= 3600, got 0.5"),
        (
            {"disturbance_step": {"torque": [1, 2e3, 3]}},
            "disturbance_step.torque[1]",
            "expected a number >= -1000",
        ),
        ({"trajectory": {"kind": "square"}}, "trajectory.kind", "expected one of sinusoid, got 'square'"),
        ({"trajectory": {"omega": -1}}, "trajectory.omega", "expected a number >= 0 <= 100, got -1"),
        (
            {"trajectory": {"omgea": 1}},
            "trajectory.omgea",
            "unknown key (allowed: amplitude, kind, offset, omega",
        ),
        ({"clean_step": {"torque": 1, "tim": 3}}, "clean_step.tim", "unknown key (allowed: time, torque)"),
        ({"quantise": True}, "quantise", "unknown key (allowed: clean_step, continuous_coarsen, "),
    ],
)
def test_scenario_bounds_and_typos(over: dict, where: str, words: str) -> None:
    _refused(parse_scenario, {**TRAJ, **over}, f"scenario.{where}", words)


def test_scenario_section_builds_the_scenario() -> None:
    _refused(parse_scenario, {"duration": 5}, "scenario.trajectory", "missing (expected a mapping)")
    d = load_yaml(CONFIGS / "paper-sim.yaml")["scenario"]
    sc = load(ScenarioConfig, d, "scenario").scenario()
    assert sc == parse_scenario(d)
    assert sc.step_time == 1.57 and sc.step_torque == (10.0, 8.0, 5.0) and sc.clean_step_time == 3.0
    assert sc.trajectory.amplitude == (1.0, 1.0, 1.0) and sc.q0 == (0.5, 0.5, 0.5)
    bare = parse_scenario(TRAJ)
    assert (bare.duration, bare.hold_s, bare.quantize, bare.continuous_coarsen) == (10.0, 3.0, True, 2)
    assert bare.clean_step_torque == (0.0, 0.0, 0.0) and bare.trajectory.omega == (1.0, 1.0, 1.0)
