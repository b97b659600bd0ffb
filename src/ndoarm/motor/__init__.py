"""The motors' protocol, pure (no bus): the motor table, the joint map, the DBC-derived codec (commands,
replies, the motor side), special frames, bus-load arithmetic and DBC generation. The python-can edge is
``ndoarm.bus``, beside this package and apart from it."""

from ndoarm.motor.busload import BusLoad, bus_load, check_bus_load, frame_bits_worst_case
from ndoarm.motor.codec import Codec
from ndoarm.motor.frames import (
    ENTER_MOTOR_MODE,
    EXIT_MOTOR_MODE,
    REJECT_REASONS,
    SET_ZERO,
    SPECIAL_FRAMES,
    CodecCounters,
    JointReply,
    MotorCommand,
    Rejected,
    is_special,
    make_special,
)
from ndoarm.motor.joints import JointMap, parse_joints

__all__ = [
    "ENTER_MOTOR_MODE",
    "EXIT_MOTOR_MODE",
    "REJECT_REASONS",
    "SET_ZERO",
    "SPECIAL_FRAMES",
    "BusLoad",
    "Codec",
    "CodecCounters",
    "JointMap",
    "JointReply",
    "MotorCommand",
    "Rejected",
    "bus_load",
    "check_bus_load",
    "frame_bits_worst_case",
    "is_special",
    "make_special",
    "parse_joints",
]
