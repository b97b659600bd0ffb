"""The joint map: which motor drives each joint, on which ids, through which gear and direction, and its
``joints:`` config section. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from ndoarm.config import ConfigError, FieldError, Key, load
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


def id_bits(m: MotorModel) -> int:
    """The width of the motor id field in the model's reply."""
    return 4 if m.reply == "damiao8" else 8


@dataclass(frozen=True, slots=True)
class JointEntry:
    """One entry of the ``joints:`` list as written; ``joint_map(i)`` is its JointMap (the defaults that
    depend on the motor or the index applied)."""

    motor: Annotated[
        str, Key("the motor model: a key of the motor table (motor/table.py)", choices=tuple(MOTORS))
    ]
    can_id: Annotated[
        int,
        Key(
            "command id = the motor's CAN id; the reply reports it in 4 bits (damiao8) or 8 (others)",
            lo=1,
            hi=0x7FF,
            expect="an integer 1..2047 (0x1..0x7ff)",
        ),
    ]
    name: Annotated[
        str | None, Key("the joint's name, an identifier (letters, digits, _)", default_note="j1, j2, j3")
    ] = None
    reply_id: Annotated[
        int | None,
        Key(
            "the id the motor answers on (master id)",
            lo=0,
            hi=0x7FF,
            expect="an integer 0..2047 (0x0..0x7ff)",
            default_note="can_id + 0x10 for a damiao8 reply, else 0",
        ),
    ] = None
    direction: Annotated[Literal[1, -1], Key("the joint's sense against the motor's", expect="1 or -1")] = 1
    zero_offset: Annotated[
        float,
        Key(
            "joint angle at motor position 0 (bound one turn either way: CHOSEN, beyond is a unit slip)",
            "rad",
            -2.0 * math.pi,
            2.0 * math.pi,
            source="CHOSEN",
        ),
    ] = 0.0
    gear_ratio: Annotated[
        float,
        Key(
            "motor output rad per joint rad (bound 1000: CHOSEN, far above any joint gearbox)",
            "",
            0.0,
            1000.0,
            lo_open=True,
            source="CHOSEN",
        ),
    ] = 1.0

    def __post_init__(self) -> None:
        if self.name is not None and not self.name.isidentifier():
            raise FieldError("name", f"expected an identifier (letters, digits, _), got {self.name!r}")
        m = motor(self.motor)
        top = (1 << id_bits(m)) - 1
        if self.can_id > top:
            raise FieldError(
                "can_id",
                f"a {m.name} reports its id in {id_bits(m)} bits: expected 1..{top}, got {self.can_id}",
            )

    def joint_map(self, i: int) -> JointMap:
        """Joint ``i``'s map: name j{i+1} and the motor's reply id (can_id + 0x10 for damiao8) by default."""
        m = motor(self.motor)
        reply_id = self.reply_id
        if reply_id is None:
            reply_id = self.can_id + 0x10 if m.reply == "damiao8" else 0
        name = f"j{i + 1}" if self.name is None else self.name
        return JointMap(
            name, m, self.can_id, reply_id, float(self.direction), self.zero_offset, self.gear_ratio
        )


def joints_of(
    entries: tuple[JointEntry, JointEntry, JointEntry], path: str = "joints"
) -> tuple[JointMap, JointMap, JointMap]:
    """The three joints' maps, and the checks across joints: ids unique, reply ids not command ids and
    shared only where the replies can be told apart, names unique."""
    out = [e.joint_map(i) for i, e in enumerate(entries)]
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


def parse_joints(d: Any, path: str = "joints") -> tuple[JointMap, JointMap, JointMap]:
    """The ``joints:`` section: 3 joints with name, motor, can_id, reply_id, direction, zero_offset,
    gear_ratio. Ids must be unique and fit the reply's motor-id field."""
    if not isinstance(d, list) or len(d) != 3:
        raise ConfigError(path, f"expected a list of 3 joints, got {d!r:.60}")
    a, b, c = (load(JointEntry, j, f"{path}[{i}]") for i, j in enumerate(d))
    return joints_of((a, b, c), path)


def reply_lsb(joints: tuple[JointMap, JointMap, JointMap]) -> tuple[Vec3, Vec3]:
    """The replies' (position, velocity) resolution per joint in joint units (the motor's LSB over the
    joint's gear ratio): the quantization cells of docs/controller.md 8h."""
    pos = tuple(j.motor.position.lsb / abs(j.gear_ratio) for j in joints)
    vel = tuple(j.motor.velocity.lsb / abs(j.gear_ratio) for j in joints)
    return (pos[0], pos[1], pos[2]), (vel[0], vel[1], vel[2])


__all__ = ["JointEntry", "JointMap", "id_bits", "joints_of", "parse_joints", "reply_lsb"]
