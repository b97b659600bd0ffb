"""Motor protocol tests. The firmware bit packing is re-implemented here from the layout table of
shared/research/anchors.md section (b) (Katz motorcontrol pack_cmd / unpack_cmd / pack_reply), not from
the project's code."""

from __future__ import annotations

import math
import random
import subprocess
import sys
import zlib

import can
import cantools
import pytest

from ndoarm.config import ConfigError
from ndoarm.motor import (
    ENTER_MOTOR_MODE,
    EXIT_MOTOR_MODE,
    SET_ZERO,
    Codec,
    JointMap,
    JointReply,
    Rejected,
    bus_load,
    check_bus_load,
    frame_bits_worst_case,
    is_special,
    parse_joints,
)
from ndoarm.motor.dbcgen import build_database, check_all
from ndoarm.motor.table import MOTORS

from .conftest import ROOT

N = 3000


# --- the firmware's bit operations, from the layout table ----------------------------------------


def f2u_nearest(x, lo, hi, bits):
    x = min(max(x, lo), hi)
    return int((x - lo) / (hi - lo) * ((1 << bits) - 1) + 0.5)


def f2u_truncate(x, lo, hi, bits):  # Katz float_to_uint
    return int((x - lo) * ((1 << bits) - 1) / (hi - lo))


def u2f(u, lo, hi, bits):  # Katz uint_to_float
    return u * (hi - lo) / ((1 << bits) - 1) + lo


def pack_cmd(p, v, kp, kd, t):
    return bytes(
        [
            p >> 8,
            p & 0xFF,
            v >> 4,
            ((v & 0xF) << 4) | (kp >> 8),
            kp & 0xFF,
            kd >> 4,
            ((kd & 0xF) << 4) | (t >> 8),
            t & 0xFF,
        ]
    )


def unpack_cmd(b):
    return (
        (b[0] << 8) | b[1],
        (b[2] << 4) | (b[3] >> 4),
        ((b[3] & 0xF) << 8) | b[4],
        (b[5] << 4) | (b[6] >> 4),
        ((b[6] & 0xF) << 8) | b[7],
    )


def pack_reply(variant, mid, p, v, t, extra=(0, 0), status=1):
    first = ((status & 0xF) << 4) | (mid & 0xF) if variant == "damiao8" else mid
    b = [first, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF]
    if variant != "katz6":
        b += list(extra)
    return bytes(b)


def ranges(m):
    return {k: getattr(m, k) for k in ("position", "velocity", "kp", "kd", "torque")}


# --- fixtures ---------------------------------------------------------------------------------------


def joints_for(model: str, reply_ids=(0x11, 0x12, 0x13)):
    m = MOTORS[model]
    return tuple(JointMap(f"j{i + 1}", m, i + 1, reply_ids[i]) for i in range(3))


def codec_for(model: str, fast: bool = True, reply_ids=(0x11, 0x12, 0x13)) -> Codec:
    js = joints_for(model, reply_ids)
    db = build_database([(j.name, j.motor, j.can_id, j.reply_id) for j in js])
    return Codec(db, js, fast=fast)


MODELS = sorted(MOTORS)


def _seed(model: str, fast: bool, what: str) -> int:
    """A fixed seed per case (zlib.crc32, not hash(): Python randomizes str hashes per process, so a
    failure could not be replayed), printed for the record."""
    seed = zlib.crc32(f"{model}/{fast}/{what}".encode())
    print(f"seed {seed} ({model}, fast={fast}, {what})")
    return seed


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("fast", [True, False])
def test_command_bytes_match_firmware_packing(model, fast):
    rnd = random.Random(_seed(model, fast, "c"))
    codec = codec_for(model, fast)
    m = MOTORS[model]
    r = ranges(m)
    for _ in range(N):
        vals = {k: rnd.uniform(rg.lo, rg.hi) for k, rg in r.items()}
        arb, data = codec.encode_command(
            0, vals["position"], vals["velocity"], vals["kp"], vals["kd"], vals["torque"]
        )
        assert arb == 1
        want = pack_cmd(*(f2u_nearest(vals[k], rg.lo, rg.hi, rg.bits) for k, rg in r.items()))
        assert data == want
        # the firmware decodes each field to within one LSB of the request (round trip)
        for (k, rg), u in zip(r.items(), unpack_cmd(data), strict=True):
            assert abs(u2f(u, rg.lo, rg.hi, rg.bits) - vals[k]) <= rg.lsb / 2 + 1e-12
            # and the firmware's truncating convention differs by at most one LSB
            assert 0 <= u - f2u_truncate(vals[k], rg.lo, rg.hi, rg.bits) <= 1


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("fast", [True, False])
def test_reply_decoding_matches_firmware_packing(model, fast):
    rnd = random.Random(_seed(model, fast, "r"))
    codec = codec_for(model, fast)
    m = MOTORS[model]
    for _ in range(N):
        j = rnd.randrange(3)
        p, v, t = rnd.randrange(1 << 16), rnd.randrange(1 << 12), rnd.randrange(1 << 12)
        extra = (rnd.randrange(256), rnd.randrange(256))
        status = rnd.choice([0, 1, 8, 9, 0xA, 0xB, 0xC, 0xD, 0xE])
        data = pack_reply(m.reply, j + 1, p, v, t, extra, status)
        out = codec.decode(0x11 + j, data)
        assert isinstance(out, JointReply), out
        assert out.joint == j
        for got, u, rg in (
            (out.position, p, m.position),
            (out.velocity, v, m.velocity),
            (out.torque, t, m.torque),
        ):
            assert math.isclose(got, u2f(u, rg.lo, rg.hi, rg.bits), rel_tol=1e-12, abs_tol=1e-12)
        if m.reply == "cubemars8":
            assert (out.temperature, out.fault) == (extra[0], extra[1])
        elif m.reply == "damiao8":
            assert out.temperature == extra[1] and out.enabled == (status == 1)
            assert out.fault == (status if status >= 8 else 0)
        else:
            assert out.fault == 0 and math.isnan(out.temperature)


@pytest.mark.parametrize("model", MODELS)
def test_fast_path_equals_cantools(model):
    rnd = random.Random(7)
    fast, slow = codec_for(model, True), codec_for(model, False)
    for _ in range(N):
        args = [rnd.uniform(-600, 600) for _ in range(5)]  # in and out of range alike
        assert fast.encode_command(1, *args) == slow.encode_command(1, *args)
        data = bytes(rnd.randrange(256) for _ in range(6 if MOTORS[model].reply == "katz6" else 8))
        data = (
            bytes([(data[0] & 0xF0) | 2]) + data[1:]
            if MOTORS[model].reply == "damiao8"
            else bytes([2]) + data[1:]
        )
        assert fast.decode(0x12, data) == slow.decode(0x12, data)
    assert fast.counters.clamped == slow.counters.clamped


def test_round_trip_through_cantools_decode_within_one_lsb():
    for model in MODELS:
        codec = codec_for(model)
        msg = codec.command_message(2)
        rnd = random.Random(3)
        for _ in range(500):
            t = rnd.uniform(MOTORS[model].torque.lo, MOTORS[model].torque.hi)
            _, data = codec.encode_torque(2, t)
            dec = msg.decode(data)
            assert abs(dec["t_ff"] - t) <= MOTORS[model].torque.lsb
            assert dec["kp"] == 0 and dec["kd"] == 0


def test_joint_mapping_direction_gear_offset():
    m = MOTORS["ak80-9"]
    js = (
        JointMap("a", m, 1, 0x11, direction=-1.0, zero_offset=0.3, gear_ratio=2.0),
        JointMap("b", m, 2, 0x12),
        JointMap("c", m, 3, 0x13),
    )
    codec = Codec(build_database([(j.name, j.motor, j.can_id, j.reply_id) for j in js]), js)
    # the motor reports +1 rad, +2 rad/s, +3 N m on its output
    raw = pack_reply(
        "cubemars8",
        1,
        f2u_nearest(1.0, -12.5, 12.5, 16),
        f2u_nearest(2.0, -50, 50, 12),
        f2u_nearest(3.0, -18, 18, 12),
    )
    out = codec.decode(0x11, raw)
    assert out.position == pytest.approx(-1.0 / 2.0 + 0.3, abs=m.position.lsb)
    assert out.velocity == pytest.approx(-1.0, abs=m.velocity.lsb)
    assert out.torque == pytest.approx(-6.0, abs=2 * m.torque.lsb)
    # a joint torque of -6 N m is +3 N m at the motor
    _, data = codec.encode_torque(0, -6.0)
    assert u2f(unpack_cmd(data)[4], -18, 18, 12) == pytest.approx(3.0, abs=m.torque.lsb)


def test_malformed_replies_are_rejected_and_counted():
    codec = codec_for("dm-j4310")
    good = pack_reply("damiao8", 1, 100, 200, 300, (30, 40), 1)
    cases = [
        (codec.decode(0x11, good[:6]), "length"),
        (codec.decode(0x11, good + b"\x00"), "length"),
        (codec.decode(0x11, b""), "length"),
        (codec.decode(0x55, good), "unknown_id"),
        (codec.decode(0x11, pack_reply("damiao8", 2, 1, 2, 3, (0, 0), 1)), "motor_id"),
        (codec.decode(0x11, good, is_extended=True), "extended"),
        (codec.decode(0x11, good, is_remote=True), "remote"),
    ]
    for out, reason in cases:
        assert isinstance(out, Rejected) and out.reason == reason, out
        assert out.detail
    assert codec.counters.rejected == {
        "length": 3,
        "unknown_id": 1,
        "motor_id": 1,
        "extended": 1,
        "remote": 1,
    }
    assert isinstance(codec.decode(0x11, good), JointReply)
    assert codec.counters.decoded == 1


def test_garbage_never_raises():
    codec = codec_for("ak80-9")
    rnd = random.Random(11)
    for _ in range(5000):
        data = bytes(rnd.randrange(256) for _ in range(rnd.randrange(0, 9)))
        codec.decode(rnd.choice([0x11, 0x12, 0x13, 0x0, 0x7FF, 0x1]), data)
    for bad in (math.nan, math.inf, -math.inf, 1e300, -1e300):
        _arb, data = codec.encode_torque(0, bad)
        assert len(data) == 8 and not is_special(data)
    assert codec.counters.nonfinite_commands[0] == 3
    assert codec.counters.clamped[0] == 4  # inf, -inf, 1e300, -1e300


def test_out_of_range_commands_are_clamped_and_counted():
    codec = codec_for("ak80-9")
    _, data = codec.encode_torque(0, 100.0)
    assert unpack_cmd(data)[4] == 0xFFF
    _, data = codec.encode_torque(0, -100.0)
    assert unpack_cmd(data)[4] == 0
    _, data = codec.encode_torque(0, 5.0)
    assert codec.counters.clamped == [2, 0, 0]


def test_a_saturated_command_never_equals_a_special_frame():
    codec = codec_for("ak80-9")
    m = MOTORS["ak80-9"]
    for raw_t, frame in ((0xFFC, ENTER_MOTOR_MODE), (0xFFD, EXIT_MOTOR_MODE), (0xFFE, SET_ZERO)):
        t = u2f(raw_t, m.torque.lo, m.torque.hi, 12)
        _, data = codec.encode_command(0, 99.0, 99.0, 999.0, 99.0, t)
        assert data != frame and not is_special(data)
        assert unpack_cmd(data)[0] == 0xFFFE  # p_des backed off one LSB, the rest as asked
        assert unpack_cmd(data)[1:] == (0xFFF, 0xFFF, 0xFFF, raw_t)
    assert codec.counters.special_guard == 3
    assert codec.special(1, "enter") == (2, bytes.fromhex("fffffffffffffffc"))
    assert codec.special(1, "exit")[1] == bytes.fromhex("fffffffffffffffd")
    assert codec.special(1, "zero")[1] == bytes.fromhex("fffffffffffffffe")


def test_shared_reply_id_is_multiplexed_on_the_motor_id():
    fast, slow = codec_for("ak80-9", True, (0, 0, 0)), codec_for("ak80-9", False, (0, 0, 0))
    for j in range(3):
        data = pack_reply("cubemars8", j + 1, 40000, 3000, 1000, (25, 0))
        a, b = fast.decode(0, data), slow.decode(0, data)
        assert a == b and a.joint == j


def test_shipped_dbc_files_equal_the_generated_ones():
    assert check_all(ROOT / "dbc", ROOT / "configs") == []
    db = cantools.database.load_file(str(ROOT / "dbc" / "platform.dbc"))
    names = {s.name for s in db.get_message_by_name("ELBOW_REPLY").signals}
    assert {"position", "velocity", "torque", "t_mos", "t_rotor", "status", "motor_id"} <= names
    assert {s.name for s in db.get_message_by_name("YAW_CMD").signals} == {
        "p_des",
        "v_des",
        "kp",
        "kd",
        "t_ff",
    }


def test_the_dbc_check_refuses_a_config_giving_a_key_twice(tmp_path):
    cfg = tmp_path / "arm.yaml"
    cfg.write_text("joints: []\njoints:\n  - {name: yaw, motor: AK80-9, can_id: 1, master_id: 17}\n")
    with pytest.raises(ConfigError, match=r"arm.yaml: joints: given twice \(lines 1 and 2\)"):
        check_all(tmp_path, tmp_path)


def test_codec_refuses_a_dbc_that_disagrees_with_the_motor_table(tmp_path):
    text = (ROOT / "dbc" / "platform.dbc").read_text()
    bad = tmp_path / "bad.dbc"
    bad.write_text(text.replace("[-10.0|10.0]", "[-12.0|12.0]", 1))
    joints = parse_joints(
        __import__("yaml").safe_load((ROOT / "configs" / "platform.yaml").read_text())["joints"]
    )
    with pytest.raises(ValueError, match=r"ELBOW_CMD\.t_ff .* motor table"):
        Codec.from_files(bad, joints)
    bad.write_text("this is not a dbc")
    with pytest.raises(ValueError, match="cannot load DBC"):
        Codec.from_files(bad, joints)
    assert Codec.from_files(ROOT / "dbc" / "platform.dbc", joints).joints == joints


def test_joint_config_errors_name_the_key():
    ok = [{"motor": "ak80-9", "can_id": i, "reply_id": 0x10 + i} for i in (1, 2, 3)]
    assert parse_joints(ok)[2].can_id == 3
    cases = [
        (
            [{**ok[0], "can_id": 2}, ok[1], ok[2]],
            r"joints\[0\]\.can_id: id 0x2 is used by more than one joint",
        ),
        ([{**ok[0], "motor": "ak10"}, ok[1], ok[2]], r"joints\[0\]\.motor: expected one of"),
        ([ok[0], {**ok[1], "direction": 2}, ok[2]], r"joints\[1\]\.direction: expected 1 or -1"),
        (
            [ok[0], ok[1], {"motor": "dm-j4310", "can_id": 20}],
            r"joints\[2\]\.can_id: a dm-j4310 reports its id in 4 bits",
        ),
        ([ok[0], ok[1], {**ok[2], "reply_id": 1}], r"joints\[2\]\.reply_id: id 0x1 is also a command id"),
        ([ok[0], ok[1], {**ok[2], "gear_ratio": 0}], r"joints\[2\]\.gear_ratio: expected a number > 0"),
        (ok[:2], r"joints: expected a list of 3 joints"),
        ([ok[0], ok[1], {**ok[2], "speed": 1}], r"joints\[2\]\.speed: unknown key"),
    ]
    for d, msg in cases:
        with pytest.raises(ConfigError, match=msg):
            parse_joints(d)


def test_bus_load_arithmetic():
    assert frame_bits_worst_case(8) == 135
    assert frame_bits_worst_case(6) == 115
    assert frame_bits_worst_case(0) == 55
    assert frame_bits_worst_case(8, extended=True) == 160
    js8 = joints_for("ak80-9")
    load = bus_load(js8, 1000.0, 1_000_000)
    assert load.frames_per_period == 6
    assert 0.70 <= load.fraction <= 0.82  # 810 bits per ms
    assert 0.70 <= bus_load(joints_for("ak80-9-katz"), 1000.0, 1e6).fraction < load.fraction
    check_bus_load(js8, 1000.0, 1e6)
    with pytest.raises(ConfigError, match=r"bus\.bitrate: 6 frames .* 162% of 500 kbit/s"):
        check_bus_load(js8, 1000.0, 500_000)


def test_capture_decodes_with_cantools_cli(tmp_path):
    """A candump log written by python-can's own logger decodes with `cantools decode` and our DBC."""
    joints = parse_joints(
        __import__("yaml").safe_load((ROOT / "configs" / "platform.yaml").read_text())["joints"]
    )
    codec = Codec.from_files(ROOT / "dbc" / "platform.dbc", joints)
    log = tmp_path / "capture.log"
    with can.Logger(str(log)) as w:
        for k in range(5):
            arb, data = codec.encode_torque(2, 0.5 * k)
            w(
                can.Message(
                    timestamp=k * 1e-3, arbitration_id=arb, data=data, is_extended_id=False, channel="vcan0"
                )
            )
            reply = pack_reply("damiao8", 3, 33000, 2100, 2100 + k, (30, 35), 1)
            w(
                can.Message(
                    timestamp=k * 1e-3 + 1e-4,
                    arbitration_id=0x13,
                    data=reply,
                    is_extended_id=False,
                    channel="vcan0",
                )
            )
    text = log.read_text()
    out = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", str(ROOT / "dbc" / "platform.dbc")],
        input=text,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.count("ELBOW_CMD(") == 5 and "kp: 0.0" in out
    assert "ELBOW_REPLY(" in out and "t_rotor: 35" in out
    png = tmp_path / "plot.png"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "cantools",
            "plot",
            str(ROOT / "dbc" / "platform.dbc"),
            "*t_ff",
            "-o",
            str(png),
        ],
        input=text,
        capture_output=True,
        text=True,
        check=True,
    )
    assert png.stat().st_size > 1000


@pytest.mark.parametrize("model", MODELS)
def test_torque_fast_path_equals_the_general_command_and_cantools(model):
    m = MOTORS[model]
    js = (
        JointMap("a", m, 1, 0x11, direction=-1.0, zero_offset=0.25, gear_ratio=1.5),
        JointMap("b", m, 2, 0x12),
        JointMap("c", m, 3, 0x13),
    )
    db = build_database([(j.name, j.motor, j.can_id, j.reply_id) for j in js])
    fast, slow, general = Codec(db, js), Codec(db, js, fast=False), Codec(db, js)
    rnd = random.Random(5)
    for _ in range(N):
        tau = rnd.choice([rnd.uniform(-40, 40), math.nan, math.inf, -math.inf])
        j = rnd.randrange(3)
        want = general.encode_command(j, js[j].zero_offset, 0.0, 0.0, 0.0, tau)
        assert fast.encode_torque(j, tau) == want == slow.encode_torque(j, tau)
    assert fast.counters.clamped == slow.counters.clamped == general.counters.clamped
    assert fast.counters.nonfinite_commands == general.counters.nonfinite_commands


@pytest.mark.parametrize("model", MODELS)
def test_motor_side_reply_encoding_matches_firmware_and_round_trips(model):
    codec = codec_for(model)
    m = MOTORS[model]
    rnd = random.Random(17)
    for _ in range(N):
        j = rnd.randrange(3)
        p, v, t = rnd.uniform(-13, 13), rnd.uniform(-55, 55), rnd.uniform(-20, 20)
        temp, code = rnd.randrange(0, 120), rnd.choice([0, 1, 8, 13])
        arb, data = codec.motor.encode_reply(j, p, v, t, temp, code)
        assert arb == 0x11 + j
        raw = [
            f2u_nearest(x, rg.lo, rg.hi, rg.bits)
            for x, rg in ((p, m.position), (v, m.velocity), (t, m.torque))
        ]
        want = pack_reply(
            m.reply, j + 1, *raw, (temp, code) if m.reply == "cubemars8" else (temp, temp), code
        )
        assert data == want
        out = codec.decode(arb, data)
        assert abs(out.position - min(max(p, -12.5), 12.5)) <= m.position.lsb / 2 + 1e-12


def test_motor_side_command_decoding():
    codec = codec_for("dm-j4310")
    _, data = codec.encode_command(1, 1.0, -2.0, 30.0, 1.5, -4.0)
    cmd = codec.motor.decode_command(2, data)
    assert cmd.joint == 1 and cmd.kind == "command"
    assert cmd.p_des == pytest.approx(1.0, abs=4e-4) and cmd.t_ff == pytest.approx(-4.0, abs=5e-3)
    assert cmd.kp == pytest.approx(30.0, abs=0.07) and cmd.kd == pytest.approx(1.5, abs=7e-4)
    for kind in ("enter", "exit", "zero"):
        assert codec.motor.decode_command(3, codec.special(2, kind)[1]).kind == kind
    assert isinstance(codec.motor.decode_command(9, data), Rejected)
    assert codec.motor.decode_command(1, data[:5]).reason == "length"
