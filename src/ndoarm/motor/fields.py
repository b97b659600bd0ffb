"""The frame layout, from the DBC: each signal as shift / mask / scale / offset on the frame read as one
big-endian integer, checked against the motor table (a DBC that disagrees is refused). The tables every
part of the codec shares. Pure (a loaded cantools database comes in)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Self

from ndoarm.motor.frames import CodecCounters, JointReply
from ndoarm.motor.joints import JointMap
from ndoarm.motor.table import Range

EXTRA_FIELDS = ("error", "temperature", "status", "t_mos", "t_rotor")


@dataclass(frozen=True, slots=True)
class _Field:
    """A signal as shift/mask on the frame read as one big-endian int, with its linear conversion."""

    name: str
    shift: int
    mask: int
    scale: float
    offset: float
    lo: float
    hi: float


def _field(sig: Any, length_bytes: int) -> _Field:
    n = sig.length
    if sig.byte_order == "big_endian":
        msb = (sig.start // 8) * 8 + (7 - sig.start % 8)  # bit index from the first byte's MSB
        shift = length_bytes * 8 - 1 - (msb + n - 1)
    else:
        if sig.start // 8 != (sig.start + n - 1) // 8:
            raise ValueError(f"signal {sig.name}: little-endian fields spanning bytes are not supported")
        shift = (length_bytes - 1 - sig.start // 8) * 8 + sig.start % 8
    if shift < 0:
        raise ValueError(f"signal {sig.name} does not fit in {length_bytes} bytes")
    lo = sig.minimum if sig.minimum is not None else float(sig.offset)
    hi = sig.maximum if sig.maximum is not None else float(sig.offset + sig.scale * ((1 << n) - 1))
    return _Field(sig.name, shift, (1 << n) - 1, float(sig.scale), float(sig.offset), float(lo), float(hi))


def _check_range(msg: Any, sig_name: str, rng: Range, where: str) -> None:
    sig = msg.get_signal_by_name(sig_name)
    want = (rng.lo, rng.hi, rng.lsb, rng.lo, rng.bits)
    got = (sig.minimum, sig.maximum, sig.scale, sig.offset, sig.length)
    if any(
        not math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-15)
        for a, b in zip(got, want, strict=True)
    ):
        raise ValueError(
            f"{where}: DBC signal {msg.name}.{sig_name} has [min, max, scale, offset, bits] = {list(got)}, "
            f"the motor table says {list(want)} (regenerate: ndoctl dbc generate)"
        )


class CodecTables:
    """The DBC's messages and derived fields for the 3 joints of a joint map."""

    def __init__(self, db: Any, joints: tuple[JointMap, JointMap, JointMap], *, fast: bool = True) -> None:
        self.joints = joints
        self.fast = fast
        self.counters = CodecCounters()
        self._cmd_msgs = []
        self._cmd_fields: list[dict[str, _Field]] = []
        self._reply_by_id: dict[int, Any] = {}
        self._reply_fields: dict[tuple[int, int], dict[str, _Field]] = {}
        self._joint_by_key: dict[tuple[int, int], int] = {}
        self._id_field: dict[int, _Field] = {}
        self._reply_sfx: dict[tuple[int, int], str] = {}
        for i, j in enumerate(joints):
            try:
                cmd = db.get_message_by_frame_id(j.can_id)
            except KeyError:
                raise ValueError(
                    f"DBC has no command message on id {j.can_id:#x} for joint {j.name}"
                ) from None
            m = j.motor
            for sig, rng in (
                ("p_des", m.position),
                ("v_des", m.velocity),
                ("kp", m.kp),
                ("kd", m.kd),
                ("t_ff", m.torque),
            ):
                _check_range(cmd, sig, rng, f"joint {j.name}")
            self._cmd_msgs.append(cmd)
            self._cmd_fields.append({s.name: _field(s, cmd.length) for s in cmd.signals})
            try:
                rep = db.get_message_by_frame_id(j.reply_id)
            except KeyError:
                raise ValueError(
                    f"DBC has no reply message on id {j.reply_id:#x} for joint {j.name}"
                ) from None
            self._reply_by_id[j.reply_id] = rep
            mux = rep.is_multiplexed()
            sfx = f"_{j.name}" if mux else ""
            mine = [s for s in rep.signals if s.multiplexer_ids is None or j.can_id in s.multiplexer_ids]
            fields = {s.name.removesuffix(sfx): _field(s, rep.length) for s in mine}
            for sig, rng in (
                ("position", j.motor.position),
                ("velocity", j.motor.velocity),
                ("torque", j.motor.torque),
            ):
                _check_range(rep, sig + sfx, rng, f"joint {j.name}")
            self._reply_sfx[(j.reply_id, j.can_id)] = sfx
            self._reply_fields[(j.reply_id, j.can_id)] = fields
            self._joint_by_key[(j.reply_id, j.can_id)] = i
            self._id_field[j.reply_id] = fields["motor_id"]
        self._cmd_len = [m.length for m in self._cmd_msgs]
        self._joint_by_cmd_id = {j.can_id: i for i, j in enumerate(joints)}
        self._reply_plan = {}
        for key, fields in self._reply_fields.items():
            j = joints[self._joint_by_key[key]]
            extras = tuple((k, fl.shift, fl.mask) for k, fl in fields.items() if k in EXTRA_FIELDS)
            self._reply_plan[key] = (
                self._joint_by_key[key],
                fields["position"],
                fields["velocity"],
                fields["torque"],
                extras,
                j.motor.reply,
                j.direction,
                j.gear_ratio,
                j.zero_offset,
            )
        self._reply_len = {rid: m.length for rid, m in self._reply_by_id.items()}
        # the decoder's fast path per (reply id, motor id): the plan flattened, and the two extra fields
        # its variant reads (fault, temperature), as shift / mask
        self._reply_flat: dict[tuple[int, int], tuple[Any, ...]] = {}
        for key, (joint, pf, vf, tf, extras, variant, d, g, zero) in self._reply_plan.items():
            ex = dict((k, (sh, mk)) for k, sh, mk in extras)
            pair = {"cubemars8": ("error", "temperature"), "damiao8": ("status", "t_rotor")}.get(variant)
            if pair is not None and not all(k in ex for k in pair):
                continue  # a DBC without them: the general path raises as it always did
            (fs, fm), (ts, tm) = (ex[pair[0]], ex[pair[1]]) if pair else ((0, 0), (0, 0))
            self._reply_flat[key] = (
                joint,
                *(pf.shift, pf.mask, pf.scale, pf.offset),
                *(vf.shift, vf.mask, vf.scale, vf.offset),
                *(tf.shift, tf.mask, tf.scale, tf.offset),
                variant,
                *(fs, fm, ts, tm),
                d,
                g,
                zero,
            )
        self._reply_read = {key: flat_reader(flat) for key, flat in self._reply_flat.items()}

    @classmethod
    def from_files(cls, dbc_path: str | Path, joints: tuple[JointMap, JointMap, JointMap], **kw: Any) -> Self:
        import cantools

        try:
            db = cantools.database.load_file(str(dbc_path), database_format="dbc", strict=True)
        except Exception as exc:  # cantools raises several types for a bad file
            raise ValueError(f"{dbc_path}: cannot load DBC ({exc})") from exc
        return cls(db, joints, **kw)


_new_reply = tuple.__new__  # JointReply(...) without its generated __new__


def flat_reader(flat: tuple[Any, ...]) -> Callable[[int, Any], JointReply]:
    """The fast path for one (reply id, motor id): its flattened plan (fields.py ``_reply_flat``) bound
    in a closure, so a reply costs its arithmetic only. The same expressions as the general path below
    in replies.py's ``decode``, bit for bit (tests/test_codec.py compares the two on random frames)."""
    joint, ps, pm, psc, po, vs, vm, vsc, vo, ts, tm, tsc, to, variant, fs, fm, es, em, d, g, zero = flat
    kind = {"cubemars8": 1, "damiao8": 2}.get(variant, 0)

    def read(n: int, c: Any) -> JointReply:
        pos = ((n >> ps) & pm) * psc + po
        vel = ((n >> vs) & vm) * vsc + vo
        tor = ((n >> ts) & tm) * tsc + to
        enabled = None
        if kind == 1:
            fault = (n >> fs) & fm
            temp = float((n >> es) & em)
        elif kind == 2:
            status = (n >> fs) & fm
            enabled = status == 1
            fault = status if status >= 8 else 0
            temp = float((n >> es) & em)
        else:
            fault = 0
            temp = math.nan
        if fault:
            c.motor_faults[joint] += 1
        c.decoded += 1
        return _new_reply(
            JointReply, (joint, d * pos / g + zero, d * vel / g, d * tor * g, temp, fault, enabled, pos)
        )

    return read
