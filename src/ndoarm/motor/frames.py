"""What the MIT-mode protocol exchanges, as values: the special frames (outside the DBC: they share the
command id), a decoded reply, a rejected frame and why, a command as a motor sees it, and the codec's
counters. Pure."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

# --- special frames (outside the DBC: they share the command id) --------------------------------------

ENTER_MOTOR_MODE = bytes([0xFF] * 7 + [0xFC])
EXIT_MOTOR_MODE = bytes([0xFF] * 7 + [0xFD])
SET_ZERO = bytes([0xFF] * 7 + [0xFE])
CLEAR_ERROR = bytes([0xFF] * 7 + [0xFB])  # Damiao firmware: clear the latched error (its manual)
SPECIAL_FRAMES = {"enter": ENTER_MOTOR_MODE, "exit": EXIT_MOTOR_MODE, "zero": SET_ZERO, "clear": CLEAR_ERROR}


def make_special(kind: str) -> bytes:
    """The 8 bytes of a special frame: 'enter', 'exit', 'zero' or 'clear'."""
    try:
        return SPECIAL_FRAMES[kind]
    except KeyError:
        raise ValueError(f"unknown special frame {kind!r}; expected enter, exit, zero or clear") from None


def is_special(data: bytes) -> bool:
    return len(data) == 8 and data[:7] == b"\xff" * 7 and data[7] in (0xFB, 0xFC, 0xFD, 0xFE)


# --- decoded results -----------------------------------------------------------------------------------


class JointReply(NamedTuple):
    joint: int  # index 0..2
    position: float  # rad, joint side
    velocity: float  # rad/s, joint side
    torque: float  # N m, joint side
    temperature: float  # degC (Damiao: rotor; Katz: nan, no sensor in the frame)
    fault: int  # 0 = none; CubeMars error code 1-6, Damiao status 8-14
    enabled: bool | None  # Damiao reports it (status 1); others: None
    motor_position: float  # rad, raw motor side (for zeroing, logs)


REJECT_REASONS = ("length", "unknown_id", "motor_id", "extended", "remote")


@dataclass(frozen=True, slots=True)
class Rejected:
    reason: str  # one of REJECT_REASONS
    arbitration_id: int
    detail: str


@dataclass(slots=True)
class CodecCounters:
    encoded: int = 0
    clamped: list[int] = field(default_factory=lambda: [0, 0, 0])
    nonfinite_commands: list[int] = field(default_factory=lambda: [0, 0, 0])
    special_guard: int = 0
    decoded: int = 0
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_REASONS, 0))
    motor_faults: list[int] = field(default_factory=lambda: [0, 0, 0])


class MotorCommand(NamedTuple):
    joint: int
    kind: str  # "command", "enter", "exit", "zero", "clear"
    p_des: float
    v_des: float
    kp: float
    kd: float
    t_ff: float
