"""Homing and calibration: the band solution, the guided move to a stop, manual zero, power-cycle
detection, and the simulated arm's power-up offsets (k * 2 pi / GR) they must see through."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from ndoarm.config import ConfigError
from ndoarm.daemon import RequestError, load_config
from ndoarm.daemon.homing import Calibration, HomingError, band_offset
from ndoarm.daemon.homing_config import ambiguity_period, parse_homing
from ndoarm.daemon.safety import State
from ndoarm.sim.config import SimConfig

from .support import BANDS, CONFIGS, HANG, LSB

STOPS = {
    "joints": [
        {"method": "stop", "direction": -1, "angle": -0.5, "speed": 0.4},
        {"method": "stop", "direction": -1, "angle": -1.9, "speed": 0.4},
        {"method": "stop", "direction": 1, "angle": 0.6, "speed": 0.4, "torque": 1.5},
    ]
}
HARD_STOPS = ((-0.5, 0.5), (-1.9, 1.5), (-0.6, 0.6))


def _cfg():
    return load_config(CONFIGS / "platform.yaml")


# --- pure -------------------------------------------------------------------------------------------


def test_the_ambiguity_period_is_one_rotor_turn_through_the_gear():
    cfg = _cfg()
    assert ambiguity_period(cfg.joints[0]) == pytest.approx(2 * math.pi / 9)  # AK80-9: 40 deg
    assert ambiguity_period(cfg.joints[2]) == pytest.approx(2 * math.pi / 10)  # DM-J4310


def test_band_takes_the_unique_candidate_and_refuses_none_or_two():
    p = 2 * math.pi / 9
    assert band_offset(-0.698 + 0.01, 0.0, (-0.3, 0.3), p) == pytest.approx(p)
    assert band_offset(0.1, 0.0, (-0.3, 0.3), p) == 0.0
    with pytest.raises(HomingError, match="no angle"):
        band_offset(0.35, 0.0, (-0.3, -0.29), p)
    with pytest.raises(HomingError, match="2 angles"):
        band_offset(0.0, 0.0, (-0.35, 0.35 + p), p)


def test_homing_config_errors_name_the_key_and_the_period():
    cfg = _cfg()
    with pytest.raises(ConfigError, match=r"homing.joints\[0\].band: 0.8000 rad wide.*0.6981"):
        parse_homing({"joints": [{"method": "band", "band": [-0.4, 0.4]}, {}, {}]}, cfg.joints, (18, 18, 7))
    with pytest.raises(ConfigError, match=r"homing.joints\[1\].angle: missing"):
        parse_homing({"joints": [{}, {"method": "stop"}, {}]}, cfg.joints, (18, 18, 7))
    with pytest.raises(ConfigError, match=r"homing.joints\[2\].torque: 9 N m exceeds"):
        parse_homing(
            {"joints": [{}, {}, {"method": "stop", "angle": 0, "torque": 9}]}, cfg.joints, (18, 18, 7)
        )
    with pytest.raises(ConfigError, match=r"homing.joints\[0\].method: expected one of"):
        parse_homing({"joints": [{"method": "magic"}, {}, {}]}, cfg.joints, (18, 18, 7))


def test_a_reply_gap_or_a_position_jump_unhomes_all_but_absolute_joints():
    cfg = _cfg()
    h = parse_homing(
        {"joints": [{"method": "band", "band": [-0.3, 0.3]}, {"method": "manual"}, {}]},
        cfg.joints,
        (18, 18, 7),
    )
    cal = Calibration(h, (0.7, 0.7, 0.63))
    cal.set(0, 0.0, "band", "")
    cal.set(1, 0.0, "manual", "")
    ok = [True] * 3
    assert cal.observe(ok, [0, 0, 0], [False] * 3, [False] * 3) == [] and cal.all_homed()
    assert cal.observe(ok, [49, 0, 70], [False] * 3, [False] * 3) == []  # absolute joint 2 stays homed
    assert cal.observe(ok, [50, 0, 0], [False] * 3, [False] * 3) == [0]
    assert cal.observe(ok, [0, 0, 0], [False, True, False], [False] * 3) == [1]
    assert cal.unhomed() == [0, 1] and "jumped" in cal.events[-1]


def test_stored_offsets_are_reused_only_where_valid():
    cfg = _cfg()
    h = parse_homing(
        {"joints": [{"method": "band", "band": [-0.3, 0.3]}, {"method": "stop", "angle": 0}, {}]},
        cfg.joints,
        (18, 18, 7),
    )
    stored = [{"by": "stop", "offset": 0.01}, {"by": "stop", "offset": 0.3}, {"by": "manual", "offset": 0.02}]
    cal = Calibration(h, (2 * math.pi / 9, 2 * math.pi / 9, 2 * math.pi / 10), stored)
    assert cal.offsets == [0.0, 0.0, 0.02]  # an absolute joint keeps its stored offset as is
    assert not any(j.homed for j in cal.joints)  # ... and still waits for a reply
    assert cal.band(0, 0.1) == pytest.approx(0.01)  # a band joint: the stored sub-period offset
    assert cal.band(0, -0.7) == pytest.approx(0.01 + 2 * math.pi / 9)


# --- the daemon with the simulated arm ----------------------------------------------------------------


def _offsets_within_one_lsb(d, turns) -> None:
    """The replied angle is quantized(true - k P): an offset within one LSB of k P is the true angle
    within one LSB (race-free, unlike comparing with the moving plant)."""
    periods = [ambiguity_period(j) for j in d.cfg.joints]
    err = [abs(d.cal.joints[i].offset - turns[i] * periods[i]) for i in range(3)]
    assert max(err) <= LSB, err


def _truth_error(r) -> list[float]:
    q = r.daemon.feedback.position()
    return [abs(q[i] - r.sim.plant.q[i]) for i in range(3)]


def test_band_homing_recovers_the_true_angles_and_enable_waits_for_it(rig):
    r = rig(SimConfig(pace="lockstep", q0=HANG, power_up_turns=(1, -2, 2)), homing=BANDS)
    d = r.daemon
    assert max(_truth_error(r)) > 0.6  # what the encoders say after power-up is off by whole periods
    with pytest.raises(RequestError, match=r"not homed in this motor power cycle: ndoctl home"):
        d.enable()
    st = d.status()
    assert not st["homing"]["all_homed"] and [j["homing_homed"] for j in st["joints"]] == [False] * 3
    res = d.home()
    assert res["homed"] == [0, 1, 2] and res["state"] == "IDLE"
    assert max(_truth_error(r)) <= LSB, _truth_error(r)
    d.enable()
    assert d.state == State.HOLD


def test_band_homing_refuses_a_joint_outside_its_band(rig):
    r = rig(SimConfig(pace="lockstep", q0=(0.0, -1.5707963, 0.31)), homing=BANDS)
    with pytest.raises(RequestError, match=r"cannot home joint 2 \(elbow\): no angle"):
        r.daemon.home()
    assert not r.daemon.cal.joints[0].homed  # all or nothing


def test_stop_homing_finds_each_stop_within_one_lsb_then_holds(rig):
    sim = SimConfig(pace="lockstep", q0=HANG, power_up_turns=(-1, 2, 1), hard_stops=HARD_STOPS)
    r = rig(sim, homing=STOPS)
    d = r.daemon
    res = d.home()
    assert res["state"] == "HOMING" and res["moving"] == [0, 1, 2]
    r.wait(lambda d: d.state != State.HOMING, "homing to end", timeout=180)
    assert d.state == State.HOLD, d.fault_reason
    assert d.cal.all_homed() and [j.by for j in d.cal.joints] == ["stop"] * 3
    _offsets_within_one_lsb(d, (-1, 2, 1))
    r.wait_sim_time(d.t + 0.3)
    assert max(_truth_error(r)) <= LSB, _truth_error(r)
    # backed off each stop: nothing presses on it any more
    for i, (lo, hi) in enumerate(HARD_STOPS):
        assert lo + 0.03 < r.sim.plant.q[i] < hi - 0.03 or i == 1


def test_a_stop_beyond_the_position_limits_is_found_and_left_for_inside_them(rig):
    """As on a real arm (and configs/vcan.yaml): the limits lie inside the hard stops."""
    lims = ((-1.2, 1.2), (-1.7, 1.7), (-1.2, 1.2))
    stops = ((-1.3, 1.3), (-1.9, 1.5), (-1.3, 1.3))
    sim = SimConfig(pace="lockstep", q0=HANG, power_up_turns=(-1, 2, 1), hard_stops=stops)
    homing = {"joints": [dict(j) for j in STOPS["joints"]]}
    homing["joints"][0]["angle"], homing["joints"][2]["angle"] = -1.3, 1.3

    def edit(cfg):
        return replace(cfg, safety=replace(cfg.safety, position_limits=lims))

    r = rig(sim, homing=homing, edit=edit)
    d = r.daemon
    d.home()
    r.wait(lambda d: d.state != State.HOMING, "homing to end", timeout=180)
    assert d.state == State.HOLD, d.fault_reason
    for i, (lo, hi) in enumerate(lims):
        assert lo < d.feedback.q[i] < hi and lo < d.motion.hold_q[i] < hi
    _offsets_within_one_lsb(d, (-1, 2, 1))
    r.wait_sim_time(d.t + 0.3)
    assert max(_truth_error(r)) <= LSB, _truth_error(r)


def test_stop_homing_without_a_stop_faults_after_max_travel(rig):
    homing = {
        "joints": [
            {"method": "stop", "direction": -1, "angle": -0.5, "speed": 0.5, "max_travel": 0.3},
            {},
            {},
        ]
    }
    r = rig(SimConfig(pace="lockstep", q0=HANG), homing=homing)
    d = r.daemon
    d.home()
    r.wait(lambda d: d.state == State.FAULT, "the fault", timeout=60)
    assert d.fault_reason.startswith("homing_failed: joint 0 moved 0.3"), d.fault_reason
    assert not d.cal.joints[0].homed


def test_manual_zero_by_offset_or_by_the_set_zero_frame(rig):
    homing = {"joints": [{"method": "manual", "pose": 0.0}, {"method": "manual"}, {}]}
    r = rig(SimConfig(pace="lockstep", q0=HANG, power_up_turns=(2, 1, 0)), homing=homing)
    d = r.daemon
    with pytest.raises(RequestError, match=r"joint 0 \(yaw\) is homed manually.*ndoctl zero --joint 0"):
        d.home()
    d.zero(0)  # held at its configured pose 0.0
    d.zero(1, pose=HANG[1], frame=True)  # the motor's own zero moves
    r.wait_sim_time(d.t + 0.05)
    assert r.sim.motors[1].zero != 0.0 and abs(d.feedback.q[1] - HANG[1]) <= LSB
    assert max(_truth_error(r)) <= LSB, _truth_error(r)
    d.enable()
    assert d.state == State.HOLD


def test_the_real_arm_config_starts_unhomed_until_zeroed_by_hand():
    cfg = load_config(CONFIGS / "can0.yaml")
    assert [j.method for j in cfg.homing.joints] == ["manual"] * 3
