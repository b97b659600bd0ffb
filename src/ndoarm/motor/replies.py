"""Motor -> host: a reply frame to a JointReply in joint units, or a counted Rejected when it cannot be
trusted (extended, remote, unknown id, wrong length, unknown motor id). Pure."""

from __future__ import annotations

import math

from ndoarm.motor.fields import EXTRA_FIELDS, CodecTables
from ndoarm.motor.frames import JointReply, Rejected


class ReplyDecoder(CodecTables):
    def decode(
        self, arbitration_id: int, data: bytes, is_extended: bool = False, is_remote: bool = False
    ) -> JointReply | Rejected:
        """A reply frame -> JointReply, or Rejected (counted) when it cannot be trusted."""
        c = self.counters
        if is_extended or is_remote:
            reason = "extended" if is_extended else "remote"
            c.rejected[reason] += 1
            return Rejected(reason, arbitration_id, f"{reason} frame on id {arbitration_id:#x}")
        idf = self._id_field.get(arbitration_id)
        if idf is None:
            c.rejected["unknown_id"] += 1
            return Rejected("unknown_id", arbitration_id, f"no joint replies on id {arbitration_id:#x}")
        want = self._reply_len[arbitration_id]
        if len(data) != want:
            c.rejected["length"] += 1
            return Rejected(
                "length", arbitration_id, f"{len(data)} bytes on id {arbitration_id:#x}, expected {want}"
            )
        n = int.from_bytes(data, "big")
        mid = (n >> idf.shift) & idf.mask
        key = (arbitration_id, mid)
        joint = self._joint_by_key.get(key)
        if joint is None:
            c.rejected["motor_id"] += 1
            return Rejected(
                "motor_id", arbitration_id, f"motor id {mid} in a reply on id {arbitration_id:#x}"
            )
        read = self._reply_read.get(key) if self.fast else None
        if read is not None:  # the fast path: the key's flattened plan in a closure (fields.flat_reader)
            return read(n, c)
        _, pf, vf, tf, extras, variant, d, g, zero = self._reply_plan[key]
        if self.fast:
            pos = ((n >> pf.shift) & pf.mask) * pf.scale + pf.offset
            vel = ((n >> vf.shift) & vf.mask) * vf.scale + vf.offset
            tor = ((n >> tf.shift) & tf.mask) * tf.scale + tf.offset
            extra = {k: (n >> sh) & mk for k, sh, mk in extras}
        else:
            sfx = self._reply_sfx[key]
            raw = self._reply_by_id[arbitration_id].decode(data, decode_choices=False)
            vals = {k.removesuffix(sfx): v for k, v in raw.items()}
            pos, vel, tor = vals["position"], vals["velocity"], vals["torque"]
            extra = {k: int(v) for k, v in vals.items() if k in EXTRA_FIELDS}
        enabled: bool | None = None
        if variant == "cubemars8":
            fault = extra["error"]
            temp = float(extra["temperature"])
        elif variant == "damiao8":
            status = extra["status"]
            enabled = status == 1
            fault = status if status >= 8 else 0
            temp = float(extra["t_rotor"])
        else:
            fault = 0
            temp = math.nan
        if fault:
            c.motor_faults[joint] += 1
        c.decoded += 1
        return JointReply(joint, d * pos / g + zero, d * vel / g, d * tor * g, temp, fault, enabled, pos)
