"""HIL, first power-up (issue 13): ndo-simarm's seeded power-up encoder offsets (k * 2 pi / GR) over vcan;
band and stop homing recover the true angles within one encoder LSB; enable is refused before homing;
injected motor faults, temperatures, error frames and bus-off (sent by ndo-simarm on the bus itself, as
a CAN controller's driver would) and a power cut each end in their named FAULT within 3 cycles and
recover through reset (+ home) without restarting ndod; the power cycle leaves the joints unhomed."""

from __future__ import annotations

import json
import math
import re
import time

import can
import numpy as np

from ndoarm.config import load_yaml
from ndoarm.motor import EXIT_MOTOR_MODE, JointReply, parse_joints
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.sim.inject import OP_ERROR_FRAME, OP_FAULT, OP_POWER_CUT, OP_TEMPERATURE, make_inject

from .conftest import ACCEL, SLOW

INJECT_ID = 0x1F0ADA00
LSB = 25.0 / 65535  # one 16-bit position step of the platform's motors
PERIODS = (2 * math.pi / 9, 2 * math.pi / 9, 2 * math.pi / 10)  # AK80-9, AK80-9, DM-J4310
HANG = (0.0, -1.5707963, 0.0)
REPLY_IDS = (0x11, 0x12, 0x13)
WAIT = 1800.0 if SLOW else 120.0
BANDS = """homing:
  joints:
    - {method: band, band: [-0.3, 0.3]}
    - {method: band, band: [-1.9, -1.25]}
    - {method: band, band: [-0.3, 0.3]}
"""
STOPS = """homing:
  joints:
    - {method: stop, direction: -1, angle: -0.5, speed: 0.5}
    - {method: stop, direction: -1, angle: -1.9, speed: 0.5}
    - {method: stop, direction: 1, angle: 0.6, speed: 0.5, torque: 1.5}
"""


def _print(*a: object) -> None:
    print(*a, flush=True)


def _inject(hil, op: int, joint: int, value: float) -> None:
    hil.bus.send(
        can.Message(arbitration_id=INJECT_ID, is_extended_id=True, data=make_inject(op, joint, value))
    )


def _events(proc, name: str) -> list[dict]:
    return [
        e
        for e in (json.loads(x) for x in proc.text().splitlines() if x.startswith("{"))
        if e["event"] == name
    ]


def _offsets_match_turns(st: dict, turns: list[int], tol: float = 1e-9) -> None:
    """Homed angle = replied + offset; replied = quantized(true - k P): offset == k P leaves <= LSB/2."""
    for i, j in enumerate(st["joints"]):
        assert j["homing_homed"], (i, j)
        assert abs(j["homing_offset"] - turns[i] * PERIODS[i]) <= tol, (i, j["homing_offset"], turns[i])


def _cycles_to_exit(frames: list, evidence) -> int:
    """Daemon cycles (its frames on joint 0's command id) from the first frame on the bus that carried the
    fault (``evidence(msg)``) to the first exit-motor-mode frame: 1 = the FAULT in the cycle that read it."""
    start = next(i for i, m in enumerate(frames) if evidence(m))
    n = 0
    for m in frames[start + 1 :]:
        if m.arbitration_id == 1 and not m.is_error_frame:
            if bytes(m.data) == EXIT_MOTOR_MODE:
                return n
            n += 1
    raise AssertionError("no exit-motor-mode frame after the fault")


def _faulted_in_3_cycles(hil, n0: int, reason: str, evidence, silent: bool = False) -> dict:
    """``silent``: the motors went quiet; the cycle in flight is answered by nobody, so the 3 cycles
    count from the first whose read found no reply (evidence: the last reply)."""
    st = hil.wait_state("FAULT", WAIT)
    # silent: a cut between two joints' replies leaves the first one reply younger, and the fault then
    # names the first joint at the limit (as right: the cycles are counted below either way)
    between = silent and re.match(r"reply_timeout: joint \d missed \d+ replies in a row", st["fault"])
    assert st["fault"].startswith(reason) or between, st["fault"]
    seen = hil.spy_caught_up()
    # silent: the last reply can come before n0 (the spy had caught up, and the motors went quiet before
    # the daemon's next command: seen once in a clean-clone run), so look back over the last few cycles
    frames = seen[max(0, n0 - 60) if silent else n0 :]
    if silent:
        last = max(i for i, m in enumerate(frames) if m.arbitration_id in REPLY_IDS)
        n = _cycles_to_exit(frames, lambda m, last=last, fr=frames: m is fr[last]) - 1
    else:
        n = _cycles_to_exit(frames, evidence)
    _print(f"HIL ({ACCEL}): {reason}: FAULT {n} cycle(s) after the bus carried it, zero torque then exit")
    assert 1 <= n <= 3, n
    assert all(abs(j["tau"]) < 1e-9 for j in st["joints"])
    return st


def _at_rest(hil) -> dict:
    """The status once the arm has settled in HOLD: no joint moving, and no joint's angle changed by
    more than an LSB over the last half second of the daemon's clock (a moving joint's reply and the
    ground truth differ by its speed times their timing, which is not what is measured)."""
    last: list[dict] = []

    def settled() -> bool:
        st = hil.status()
        if last and st["t"] - last[-1]["t"] < 0.5:
            return False
        last.append(st)
        if len(last) < 2 or max(abs(j["qd"]) for j in st["joints"]) >= 0.05:
            return False
        return all(abs(a["q"] - b["q"]) <= LSB for a, b in zip(last[-2]["joints"], st["joints"], strict=True))

    hil.wait_for(settled, "the arm at rest in HOLD", WAIT)
    return last[-1]


def test_band_homing_injected_faults_and_a_power_cycle_over_vcan(hil):
    cfg = hil.config(
        f"  power_up_turns: [1, -2, 2]\n  inject_id: {INJECT_ID}\n  q0: [{HANG[0]}, {HANG[1]}, {HANG[2]}]\n",
        replies_timeout_s=0.3 if SLOW else 0.1,
        top=BANDS,
    )
    hil.watch_bus()
    sim = hil.simarm(cfg, truth=False)
    hil.ndod(cfg)
    r = hil.ctl("enable", check=False)
    assert r.returncode == 1 and "not homed in this motor power cycle" in r.stderr, r.stderr
    hil.ctl("home")
    st = hil.status()
    _offsets_match_turns(st, [1, -2, 2])
    err = [abs(j["q"] - HANG[i]) for i, j in enumerate(st["joints"])]  # at rest, hanging, since power-up
    _print(f"HIL ({ACCEL}): band homing |q - q_true| {err} rad (one LSB {LSB:.2e})")
    assert max(err) <= LSB
    hil.ctl("enable")

    codec = codec_for_config(cfg, parse_joints(load_yaml(cfg)["joints"]))

    def reply(m) -> JointReply | None:
        if m.is_error_frame or m.arbitration_id not in REPLY_IDS:
            return None
        r = codec.decode(m.arbitration_id, bytes(m.data))
        return r if isinstance(r, JointReply) else None

    def coded(m) -> bool:
        r = reply(m)
        return r is not None and r.joint == 0 and r.fault == 2

    def hot(m) -> bool:
        r = reply(m)
        return r is not None and r.joint == 1 and r.temperature >= 85

    def error_frame(m) -> bool:
        return m.is_error_frame

    cases = (
        ((OP_FAULT, 0, 2.0), "motor_fault: joint 0 reports code 0x2 (over-current)", coded, None),
        ((OP_TEMPERATURE, 1, 85.0), "over_temperature: joint 1 at 85 degC", hot, (OP_TEMPERATURE, 1, 40.0)),
        (
            (OP_ERROR_FRAME, 0, 0),
            "bus_error: the bus went error-passive",
            error_frame,
            (OP_ERROR_FRAME, 0, 4),
        ),
        ((OP_ERROR_FRAME, 0, 1), "bus_error: the bus went bus-off", error_frame, (OP_ERROR_FRAME, 0, 2)),
    )
    for inject, reason, evidence, undo in cases:
        n0 = len(hil.spy.frames)
        _inject(hil, *inject)
        _faulted_in_3_cycles(hil, n0, reason, evidence)
        if undo is None:
            hil.ctl("clear-faults")
        else:
            _inject(hil, *undo)
        hil.wait_for(lambda: hil.status()["bus"]["state"] == "error-active", "the bus back", WAIT)
        hil.ctl("reset")
        hil.ctl("enable")  # no restart, and still homed: the motors kept their power

    hil.ctl("start", "paper")
    hil.wait_for(lambda: hil.status()["state"] == "RUNNING" and hil.status()["t"] > 2.0, "tracking", WAIT)
    n0 = len(hil.spy.frames)
    _inject(hil, OP_POWER_CUT, 0, 0.1)
    _faulted_in_3_cycles(hil, n0, "reply_timeout: no motor answers", None, silent=True)
    hil.wait_for(
        lambda: all(j["reply_age_cycles"] == 0 for j in hil.status()["joints"]), "the motors back", WAIT
    )
    st = hil.status()
    assert not any(j["homing_homed"] for j in st["joints"]), st["homing"]
    turns = _events(sim, "simarm_power_up")[-1]["turns"]
    hil.ctl("reset")
    r = hil.ctl("enable", check=False)
    assert r.returncode == 1 and "not homed" in r.stderr
    hil.wait_for(lambda: max(abs(j["qd"]) for j in hil.status()["joints"]) < 0.05, "the arm at rest", WAIT)
    hil.ctl("home")
    _offsets_match_turns(hil.status(), turns)
    hil.ctl("enable")
    assert hil.status()["state"] == "HOLD"


def test_stop_homing_over_vcan_finds_every_stop_within_one_lsb(hil):
    cfg = hil.config(
        "  power_up_turns: [-1, 2, 1]\n  hard_stops: [[-0.5, 0.5], [-1.9, 1.5], [-0.6, 0.6]]\n"
        f"  q0: [{HANG[0]}, {HANG[1]}, {HANG[2]}]\n",
        top=STOPS,
    )
    sim = hil.simarm(cfg)
    hil.ndod(cfg)
    r = hil.ctl("enable", check=False)
    assert r.returncode == 1 and "not homed" in r.stderr
    t0 = time.monotonic()
    out = hil.ctl("home").stdout
    assert "state HOLD" in out and out.count("moving to its stop") == 3, out
    st = _at_rest(hil)
    assert st["state"] == "HOLD" and [j["homing_by"] for j in st["joints"]] == ["stop"] * 3
    _offsets_match_turns(st, [-1, 2, 1], tol=LSB)  # the stop found within one LSB: the period too
    q = [j["q"] for j in st["joints"]]
    t_status = st["t"]
    assert sim.stop() == 0
    truth = np.genfromtxt(hil.tmp / "truth.csv", delimiter=",", names=True)
    row = int(np.argmin(np.abs(truth["t"] - (t_status - 1e-3))))  # the reply: one period old
    err = [abs(q[i] - truth[f"q{i + 1}"][row]) for i in range(3)]
    _print(f"HIL ({ACCEL}): stop homing in {time.monotonic() - t0:.0f} s; |q - q_true| {err} rad")
    assert max(err) <= LSB
