"""The motor's side of the protocol (ndo-simarm): what a motor makes of a command frame, and its reply
in its variant from motor-side values. Pure."""

from __future__ import annotations

from ndoarm.motor.fields import CodecTables
from ndoarm.motor.frames import SPECIAL_FRAMES, MotorCommand, Rejected


class MotorSide:
    """The motor's view of a codec's frame layout (``codec.motor``): a value of its own, not a base of
    the host-side Codec."""

    def __init__(self, tables: CodecTables) -> None:
        self.t = tables

    def decode_command(self, arbitration_id: int, data: bytes) -> MotorCommand | Rejected:
        """What a motor makes of a frame on its command id: a special frame or the five fields in motor
        units (no joint mapping: the motor knows nothing of the arm)."""
        joint = self.t._joint_by_cmd_id.get(arbitration_id)
        if joint is None:
            return Rejected("unknown_id", arbitration_id, f"no joint is commanded on id {arbitration_id:#x}")
        if len(data) != self.t._cmd_len[joint]:
            return Rejected("length", arbitration_id, f"{len(data)} bytes on command id {arbitration_id:#x}")
        data = bytes(data)
        for kind, frame in SPECIAL_FRAMES.items():
            if data == frame:
                return MotorCommand(joint, kind, 0.0, 0.0, 0.0, 0.0, 0.0)
        n = int.from_bytes(data, "big")
        f = self.t._cmd_fields[joint]
        v = [
            ((n >> f[k].shift) & f[k].mask) * f[k].scale + f[k].offset
            for k in ("p_des", "v_des", "kp", "kd", "t_ff")
        ]
        return MotorCommand(joint, "command", v[0], v[1], v[2], v[3], v[4])

    def encode_reply(
        self,
        joint: int,
        position: float,
        velocity: float,
        torque: float,
        temperature: float = 25.0,
        code: int = 0,
    ) -> tuple[int, bytes]:
        """A motor's reply in its variant, from motor-side values (clamped to the frame's ranges, round to
        nearest). ``code``: CubeMars error code, or the Damiao status nibble (1 = enabled)."""
        j = self.t.joints[joint]
        f = self.t._reply_fields[(j.reply_id, j.can_id)]
        vals: dict[str, float] = {
            "motor_id": j.can_id,
            "position": position,
            "velocity": velocity,
            "torque": torque,
        }
        if j.motor.reply == "cubemars8":
            vals |= {"temperature": temperature, "error": code}
        elif j.motor.reply == "damiao8":
            vals |= {"status": code, "t_mos": temperature, "t_rotor": temperature}
        n = 0
        for name, v in vals.items():
            fl = f[name]
            if not v > fl.lo:  # NaN too
                v = fl.lo
            elif v > fl.hi:
                v = fl.hi
            raw = int((v - fl.offset) / fl.scale + 0.5)
            n |= min(raw, fl.mask) << fl.shift
        return j.reply_id, n.to_bytes(self.t._reply_len[j.reply_id], "big")
