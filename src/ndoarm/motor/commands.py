"""Host -> motor: MIT-mode commands in joint units, clamped to the motor's ranges (counted), never equal
to a special frame; the loop's torque-only fast path; the special frames. Pure."""

from __future__ import annotations

import math
from typing import Any

from ndoarm.motor.fields import CodecTables
from ndoarm.motor.frames import is_special, make_special

_INFS = (math.inf, -math.inf)


class CommandEncoder(CodecTables):
    def _init_torque_plan(self) -> None:
        """The torque frame's constant bits and the t_ff field, per joint, computed once from the DBC."""
        joints = self.joints
        self._torque_plan = []
        for i, j in enumerate(joints):
            f = self._cmd_fields[i]
            base = int.from_bytes(self._pack_command(i, [0.0, 0.0, 0.0, 0.0, f["t_ff"].offset]), "big")
            t = f["t_ff"]
            self._torque_plan.append(
                (
                    j.can_id,
                    base,
                    j.direction / j.gear_ratio,
                    t.lo,
                    t.hi,
                    t.offset,
                    t.scale,
                    t.mask,
                    t.shift,
                    self._cmd_len[i],
                )
            )

    # -- commands -----------------------------------------------------------------------------------

    def command_message(self, joint: int) -> Any:
        return self._cmd_msgs[joint]

    def encode_command(
        self, joint: int, p_des: float, v_des: float, kp: float, kd: float, t_ff: float
    ) -> tuple[int, bytes]:
        """(arbitration id, 8 bytes) of an MIT-mode command in joint units. Every field is clamped to
        the motor's range first (a clamp is counted; NaN becomes 0 and is counted as non-finite); the
        bytes never equal a special frame."""
        j = self.joints[joint]
        c = self.counters
        m = j.motor
        d, g = j.direction, j.gear_ratio
        vals = (
            d * (p_des - j.zero_offset) * g,
            d * v_des * g,
            kp / (g * g),  # joint stiffness -> motor stiffness
            kd / (g * g),
            d * t_ff / g,
        )
        clamped = False
        out = []
        for v, rng in zip(vals, (m.position, m.velocity, m.kp, m.kd, m.torque), strict=True):
            if v != v or v in (math.inf, -math.inf):
                c.nonfinite_commands[joint] += 1
                v = 0.0 if v != v else v
            if v < rng.lo:
                v = rng.lo
                clamped = True
            elif v > rng.hi:
                v = rng.hi
                clamped = True
            out.append(v)
        if clamped:
            c.clamped[joint] += 1
        data = self._pack_command(joint, out)
        if is_special(data):  # only all-max fields with t_ff raw 0xFFC..0xFFE: back p_des off one LSB
            c.special_guard += 1
            out[0] = m.position.hi - m.position.lsb
            data = self._pack_command(joint, out)
        c.encoded += 1
        return j.can_id, data

    def encode_torque(self, joint: int, tau: float) -> tuple[int, bytes]:
        """Torque control: kp = kd = 0, torque in the feed-forward field (the loop's call). Same bytes
        and counters as ``encode_command(joint, zero_offset, 0, 0, 0, tau)``; on the fast path only the
        t_ff field is packed, onto the other fields' bits computed once from the DBC."""
        if not self.fast:
            return self.encode_command(joint, self.joints[joint].zero_offset, 0.0, 0.0, 0.0, tau)
        can_id, base, k, lo, hi, off, scale, mask, shift, length = self._torque_plan[joint]
        c = self.counters
        v = k * tau
        if v != v or v in _INFS:
            c.nonfinite_commands[joint] += 1
            if v != v:
                v = 0.0
        if v < lo:
            v = lo
            c.clamped[joint] += 1
        elif v > hi:
            v = hi
            c.clamped[joint] += 1
        raw = int((v - off) / scale + 0.5)
        if raw > mask:
            raw = mask
        c.encoded += 1
        # kp = kd = 0: the frame can never be a special frame
        return can_id, (base | (raw << shift)).to_bytes(length, "big")

    def _pack_command(self, joint: int, vals: list[float]) -> bytes:
        if not self.fast:
            msg = self._cmd_msgs[joint]
            return bytes(
                msg.encode(
                    {"p_des": vals[0], "v_des": vals[1], "kp": vals[2], "kd": vals[3], "t_ff": vals[4]},
                    strict=False,
                )
            )
        f = self._cmd_fields[joint]
        n = 0
        for name, v in zip(("p_des", "v_des", "kp", "kd", "t_ff"), vals, strict=True):
            fl = f[name]
            raw = int((v - fl.offset) / fl.scale + 0.5)  # v is clamped: raw in 0..mask
            if raw > fl.mask:
                raw = fl.mask
            n |= raw << fl.shift
        return n.to_bytes(self._cmd_len[joint], "big")

    def special(self, joint: int, kind: str) -> tuple[int, bytes]:
        return self.joints[joint].can_id, make_special(kind)
