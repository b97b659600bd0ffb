"""Fault injection into a running ndo-simarm over its own bus (HIL tests; a mixin of SimArm): a frame on
the configured extended id ``sim.inject_id`` acts at once. Also the motors' power-up state: each
single-turn rotor encoder's offset of k * 2 pi / GR (``sim.power_up_turns``), drawn again after every
power cut (MIT-mode firmware keeps no zero).

Frame: 8 bytes, ``<BBxxf``: op, joint, value.
  1 fault code (value: the code; 0 clears)      2 temperature (value: degC; joint 255 = every joint)
  3 error frame (value: ERROR_FRAMES index)      4 power cut of every motor (value: seconds, sim time)
  5 contact: an external torque on the joint from now on (value: N m; 0 takes the joint's contacts away)
"""

from __future__ import annotations

import math
import struct
from typing import Any

import can

from ndoarm.sim.config import Disturbance

INJECT = struct.Struct("<BBxxf")
OP_FAULT, OP_TEMPERATURE, OP_ERROR_FRAME, OP_POWER_CUT, OP_CONTACT = 1, 2, 3, 4, 5
# (name, can_id class bits, data[1] controller state) as the kernel reports them (linux/can/error.h)
ERROR_FRAMES = (
    ("error-passive", 0x004, 0x30),
    ("bus-off", 0x040, 0x00),
    ("restarted", 0x100, 0x00),
    ("no-ack", 0x020, 0x00),
    ("error-active", 0x004, 0x40),
)


def make_inject(op: int, joint: int, value: float) -> bytes:
    """The bytes of an injection frame (tests send them on ``sim.inject_id``)."""
    return INJECT.pack(op, joint, value)


def error_frame(kind: str) -> can.Message:
    """An error frame as a CAN controller's driver would deliver it."""
    for name, cls, ctrl in ERROR_FRAMES:
        if name == kind:
            return can.Message(
                arbitration_id=cls, data=bytes([0, ctrl, 0, 0, 0, 0, 0, 0]), is_error_frame=True
            )
    raise ValueError(f"unknown error frame {kind!r}; known: {', '.join(n for n, _, _ in ERROR_FRAMES)}")


class Injections:
    """Needs the SimArm's cfg, motors, joints, rng, bus, counters, log, now()."""

    cfg: Any
    motors: Any
    plant: Any
    temperatures: list[float]
    _powered_once: bool = False  # the configured power_up_turns are the first power-up's only
    extra_cuts: list[tuple[float, float]]

    def power_up(self) -> None:
        """Each motor as after power-up: its encoder's zero k turns of the rotor off the true angle."""
        turns = self.cfg.power_up_turns
        if turns is None:
            ks = (0, 0, 0)
        elif turns == "random" or self._powered_once:
            ks = tuple(self.rng.randint(-3, 3) for _ in range(3))
        else:
            ks = turns
        self._powered_once = True
        self.turns = ks
        for m, k in zip(self.motors, ks, strict=True):
            m.zero = k * 2.0 * math.pi / m.model.gear_ratio
            m.fault_code = 0
        if self.log:
            self.log.info("simarm_power_up", turns=list(ks))

    def inject(self, data: bytes) -> None:
        if len(data) != INJECT.size:
            self.counters["rejected"] += 1
            return
        op, joint, value = INJECT.unpack(data)
        self.counters["injected"] = self.counters.get("injected", 0) + 1
        self.last_inject_t = self.now()
        if op == OP_FAULT and joint < 3:
            self.motors[joint].fault_code = int(value)
        elif op == OP_TEMPERATURE:
            for i in range(3) if joint == 255 else [joint] if joint < 3 else []:
                self.temperatures[i] = float(value)
        elif op == OP_ERROR_FRAME and 0 <= int(value) < len(ERROR_FRAMES):
            self.bus.send(error_frame(ERROR_FRAMES[int(value)][0]))
        elif op == OP_POWER_CUT and value > 0.0:
            self.extra_cuts.append((self.now(), float(value)))
        elif op == OP_CONTACT and joint < 3 and math.isfinite(value):
            p = self.plant
            kept = tuple(x for x in p.disturbances if not (x.kind == "contact" and x.joint == joint))
            if value != 0.0:  # a step from the plant's present instant (plant.disturbance_at)
                kept = (*kept, Disturbance("contact", joint, float(value), time=p.t))
            p.disturbances = kept
        else:
            self.counters["rejected"] += 1
            return
        if self.log:
            self.log.info("simarm_inject", op=op, joint=joint, value=value, t=self.now())
