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

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from ndoarm.config import ConfigError, as_number, check_keys, choice, section
from ndoarm.motors import MOTORS, MotorModel, Range, motor

# --- special frames (outside the DBC: they share the command id) --------------------------------------

ENTER_MOTOR_MODE = bytes([0xFF] * 7 + [0xFC])
EXIT_MOTOR_MODE = bytes([0xFF] * 7 + [0xFD])
SET_ZERO = bytes([0xFF] * 7 + [0xFE])
SPECIAL_FRAMES = {"enter": ENTER_MOTOR_MODE, "exit": EXIT_MOTOR_MODE, "zero": SET_ZERO}


def make_special(kind: str) -> bytes:
    """The 8 bytes of a special frame: 'enter', 'exit' or 'zero'."""
    try:
        return SPECIAL_FRAMES[kind]
    except KeyError:
        raise ValueError(f"unknown special frame {kind!r}; expected enter, exit or zero") from None


def is_special(data: bytes) -> bool:
    return len(data) == 8 and data[:7] == b"\xff" * 7 and data[7] in (0xFC, 0xFD, 0xFE)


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


# --- fields derived from the DBC ------------------------------------------------------------------------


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


class Codec:
    """Encode torque commands and decode replies for the 3 joints of a joint map, with a loaded DBC."""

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
        self._reply_plan = {}
        for key, fields in self._reply_fields.items():
            j = joints[self._joint_by_key[key]]
            extras = tuple((k, fl.shift, fl.mask) for k, fl in fields.items() if k in _EXTRA)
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

    @classmethod
    def from_files(
        cls, dbc_path: str | Path, joints: tuple[JointMap, JointMap, JointMap], **kw: Any
    ) -> Codec:
        import cantools

        try:
            db = cantools.database.load_file(str(dbc_path), database_format="dbc", strict=True)
        except Exception as exc:  # cantools raises several types for a bad file
            raise ValueError(f"{dbc_path}: cannot load DBC ({exc})") from exc
        return cls(db, joints, **kw)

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

    # -- replies ------------------------------------------------------------------------------------

    def decode(
        self, arbitration_id: int, data: bytes, *, is_extended: bool = False, is_remote: bool = False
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
            extra = {k: int(v) for k, v in vals.items() if k in _EXTRA}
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

    # -- the motor side (ndo-simarm) ------------------------------------------------------------

    def decode_command(self, arbitration_id: int, data: bytes) -> MotorCommand | Rejected:
        """What a motor makes of a frame on its command id: a special frame or the five fields in motor
        units (no joint mapping: the motor knows nothing of the arm)."""
        joint = self._joint_by_cmd_id.get(arbitration_id)
        if joint is None:
            return Rejected("unknown_id", arbitration_id, f"no joint is commanded on id {arbitration_id:#x}")
        if len(data) != self._cmd_len[joint]:
            return Rejected("length", arbitration_id, f"{len(data)} bytes on command id {arbitration_id:#x}")
        data = bytes(data)
        for kind, frame in SPECIAL_FRAMES.items():
            if data == frame:
                return MotorCommand(joint, kind, 0.0, 0.0, 0.0, 0.0, 0.0)
        n = int.from_bytes(data, "big")
        f = self._cmd_fields[joint]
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
        j = self.joints[joint]
        f = self._reply_fields[(j.reply_id, j.can_id)]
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
        return j.reply_id, n.to_bytes(self._reply_len[j.reply_id], "big")


class MotorCommand(NamedTuple):
    joint: int
    kind: str  # "command", "enter", "exit", "zero"
    p_des: float
    v_des: float
    kp: float
    kd: float
    t_ff: float


_EXTRA = ("error", "temperature", "status", "t_mos", "t_rotor")
_INFS = (math.inf, -math.inf)


# --- bus load ---------------------------------------------------------------------------------------------


def frame_bits_worst_case(data_bytes: int, extended: bool = False) -> int:
    """Worst-case length in bits of a classical CAN data frame including bit stuffing and the
    3-bit interframe space (Davis, Burns, Bril, Lukkien 2007: 8n + 47 + floor((34 + 8n - 1)/4) for an
    11-bit id; 8n + 67 + floor((54 + 8n - 1)/4) for a 29-bit id)."""
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"a classical CAN frame carries 0..8 bytes, got {data_bytes}")
    n8 = 8 * data_bytes
    if extended:
        return n8 + 67 + (54 + n8 - 1) // 4
    return n8 + 47 + (34 + n8 - 1) // 4


@dataclass(frozen=True, slots=True)
class BusLoad:
    frames_per_period: int
    bits_per_period: int
    period_s: float
    bitrate: float

    @property
    def fraction(self) -> float:
        return self.bits_per_period / (self.bitrate * self.period_s)


def bus_load(joints: tuple[JointMap, ...], rate_hz: float, bitrate: float) -> BusLoad:
    """One command and one reply per joint per control period, worst-case stuffing."""
    from ndoarm.dbcgen import reply_length

    bits = sum(frame_bits_worst_case(8) + frame_bits_worst_case(reply_length(j.motor)) for j in joints)
    return BusLoad(2 * len(joints), bits, 1.0 / rate_hz, bitrate)


def check_bus_load(
    joints: tuple[JointMap, ...], rate_hz: float, bitrate: float, max_fraction: float = 0.9, path: str = "bus"
) -> BusLoad:
    """Refuse a configuration whose worst-case load exceeds ``max_fraction`` of the bitrate (CHOSEN
    default 0.9: room for error frames and retransmissions)."""
    load = bus_load(joints, rate_hz, bitrate)
    if load.fraction > max_fraction:
        raise ConfigError(
            f"{path}.bitrate",
            f"{load.frames_per_period} frames of {load.bits_per_period} worst-case bits every "
            f"{load.period_s * 1e3:g} ms need {load.fraction:.0%} of {bitrate / 1e3:g} kbit/s "
            f"(limit {max_fraction:.0%}); raise the bitrate or lower controller.rate_hz",
        )
    return load
