"""The joint map: which motor drives each joint, on which ids, through which gear and direction, and its
``joints:`` config section. Pure."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ndoarm.config import ConfigError, as_number, check_keys, choice, section
from ndoarm.motor.table import MOTORS, MotorModel, motor

Vec3 = tuple[float, float, float]

# --- joint map ----------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class JointMap:
    name: str
    motor: MotorModel
    can_id: int  # command id = the motor's CAN id
    reply_id: int  # the id the motor answers on (master id)
    direction: float = 1.0  # +1 or -1
    zero_offset: float = 0.0  # rad, joint angle at motor position 0
    gear_ratio: float = 1.0  # motor output rad per joint rad


def _int(d: Any, key: str, path: str, lo: int, hi: int, default: int | None = None) -> int:
    p = f"{path}.{key}"
    v = d.get(key, default)
    if v is None:
        raise ConfigError(p, f"missing (expected an integer {lo}..{hi})")
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ConfigError(p, f"expected an integer {lo}..{hi} (0x{lo:x}..0x{hi:x}), got {v!r}")
    return v


def parse_joints(d: Any, path: str = "joints") -> tuple[JointMap, JointMap, JointMap]:
    """The ``joints:`` section: 3 joints with name, motor, can_id, reply_id, direction, zero_offset,
    gear_ratio. Ids must be unique and fit the reply's motor-id field."""
    if not isinstance(d, list) or len(d) != 3:
        raise ConfigError(path, f"expected a list of 3 joints, got {d!r:.60}")
    out: list[JointMap] = []
    for i, j in enumerate(d):
        jp = f"{path}[{i}]"
        j = section(j, jp)
        check_keys(j, jp, {"name", "motor", "can_id", "reply_id", "direction", "zero_offset", "gear_ratio"})
        name = j.get("name", f"j{i + 1}")
        if not isinstance(name, str) or not name.isidentifier():
            raise ConfigError(f"{jp}.name", f"expected an identifier (letters, digits, _), got {name!r}")
        m = motor(choice(j, "motor", jp, tuple(MOTORS), None))
        can_id = _int(j, "can_id", jp, 1, 0x7FF)
        if m.reply == "damiao8" and can_id > 0xF:
            raise ConfigError(
                f"{jp}.can_id", f"a {m.name} reports its id in 4 bits: expected 1..15, got {can_id}"
            )
        if m.reply != "damiao8" and can_id > 0xFF:
            raise ConfigError(
                f"{jp}.can_id", f"a {m.name} reports its id in 8 bits: expected 1..255, got {can_id}"
            )
        default_reply = can_id + 0x10 if m.reply == "damiao8" else 0
        reply_id = _int(j, "reply_id", jp, 0, 0x7FF, default_reply)
        direction = j.get("direction", 1)
        if direction not in (1, -1) or isinstance(direction, bool):
            raise ConfigError(f"{jp}.direction", f"expected 1 or -1, got {direction!r}")
        zero = as_number(j.get("zero_offset", 0.0), f"{jp}.zero_offset")
        gear = as_number(j.get("gear_ratio", 1.0), f"{jp}.gear_ratio", lo=0.0, lo_open=True)
        out.append(JointMap(name, m, can_id, reply_id, float(direction), zero, gear))
    cmd_ids = [j.can_id for j in out]
    for i, j in enumerate(out):
        if cmd_ids.count(j.can_id) > 1:
            raise ConfigError(f"{path}[{i}].can_id", f"id {j.can_id:#x} is used by more than one joint")
        if j.reply_id in cmd_ids:
            raise ConfigError(f"{path}[{i}].reply_id", f"id {j.reply_id:#x} is also a command id")
        shared = [k for k in out if k.reply_id == j.reply_id]
        if len(shared) > 1 and (len({k.motor.reply for k in shared}) > 1 or j.motor.reply == "damiao8"):
            raise ConfigError(
                f"{path}[{i}].reply_id",
                f"id {j.reply_id:#x} is shared by joints whose replies cannot be told apart",
            )
    if len({j.name for j in out}) != 3:
        raise ConfigError(path, "joint names must be unique")
    return (out[0], out[1], out[2])


def reply_lsb(joints: tuple[JointMap, JointMap, JointMap]) -> tuple[Vec3, Vec3]:
    """The replies' (position, velocity) resolution per joint in joint units (the motor's LSB over the
    joint's gear ratio): the quantization cells of docs/controller.md 8h."""
    pos = tuple(j.motor.position.lsb / abs(j.gear_ratio) for j in joints)
    vel = tuple(j.motor.velocity.lsb / abs(j.gear_ratio) for j in joints)
    return (pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2])
