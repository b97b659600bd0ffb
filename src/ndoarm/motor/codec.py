"""MIT-mode motor protocol, pure (no bus): joint mapping, torque commands, special frames, reply decoding
and bus-load arithmetic. The DBC (dbc/, generated from the motor table) is the one source of truth for
the frame layout: :class:`Codec` loads its cantools ``Message`` objects once, checks their ranges against
the motor table, and derives from their signals a packer on Python ints that the 1 kHz loop uses
(``fast=True``, the default); ``fast=False`` encodes and decodes through cantools itself. Tests
cross-check the two on thousands of random frames.

Conventions (docs/protocol.md):
- rounding: clamp to the field's range, then round to nearest (cantools' convention; the Katz firmware's
  ``float_to_uint`` truncates, so a firmware-packed frame can be 1 LSB lower);
- joint <-> motor: q = direction * p_motor / gear_ratio + zero_offset, qd = direction * v_motor / gear_ratio,
  tau_joint = direction * gear_ratio * tau_motor (ideal gearbox between motor output and joint).
- nothing here raises into the caller's loop for bad input: commands are clamped (and counted), replies
  that cannot be trusted come back as :class:`Rejected` (and are counted).
"""

from __future__ import annotations

from typing import Any

from ndoarm.motor.commands import CommandEncoder
from ndoarm.motor.joints import JointMap
from ndoarm.motor.motor_side import MotorSide
from ndoarm.motor.replies import ReplyDecoder


class Codec(CommandEncoder, ReplyDecoder):
    """Encode torque commands and decode replies for the 3 joints of a joint map, with a loaded DBC;
    ``motor``: the motors' side of the same frames (what a motor makes of a command, its reply)."""

    def __init__(self, db: Any, joints: tuple[JointMap, JointMap, JointMap], *, fast: bool = True) -> None:
        super().__init__(db, joints, fast=fast)
        self._init_torque_plan()
        self.motor = MotorSide(self)
