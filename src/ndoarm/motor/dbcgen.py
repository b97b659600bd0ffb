"""Generate the arm's DBC files from the motor table and the joint map (cantools writes the DBC text).

One DBC per shipped config with a ``joints`` section: per joint a command message ``<JOINT>_CMD`` on its
``can_id`` (p_des, v_des, kp, kd, t_ff) and its reply on ``reply_id``: ``<JOINT>_REPLY`` with position,
velocity, torque (+ temperature and error / status and temperatures, by reply variant). Joints that share
a reply id (CubeMars / Katz motors all answering on the master id) share one reply message multiplexed on
the ``motor_id`` byte. Special frames (enter / exit motor mode, set zero) are raw bytes on the command id
and are not described here (they would decode as a saturated command).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from cantools.database import Database, Message, Signal
from cantools.database.can.node import Node
from cantools.database.conversion import LinearConversion

from ndoarm.motor.table import MotorModel, Range, reply_length

HOST = "HOST"


def _sig(
    name: str,
    start: int,
    length: int,
    rng: Range | None,
    unit: str,
    receiver: str,
    *,
    big_endian: bool = True,
    mux: bool = False,
    mux_ids: list[int] | None = None,
) -> Signal:
    if rng is None:
        conv = LinearConversion(scale=1, offset=0, is_float=False)
        lo, hi = 0, (1 << length) - 1
    else:
        conv = LinearConversion(scale=rng.lsb, offset=rng.lo, is_float=False)
        lo, hi = rng.lo, rng.hi
    return Signal(
        name,
        start=start,
        length=length,
        byte_order="big_endian" if big_endian else "little_endian",
        is_signed=False,
        conversion=conv,
        minimum=lo,
        maximum=hi,
        unit=unit,
        receivers=[receiver],
        is_multiplexer=mux,
        multiplexer_ids=mux_ids,
        multiplexer_signal="motor_id" if mux_ids else None,
    )


def command_signals(m: MotorModel, receiver: str) -> list[Signal]:
    """MIT-mode command: p 16 bit, v 12, kp 12, kd 12, t 12, big-endian (anchors.md section b)."""
    return [
        _sig("p_des", 7, 16, m.position, "rad", receiver),
        _sig("v_des", 23, 12, m.velocity, "rad/s", receiver),
        _sig("kp", 27, 12, m.kp, "Nm/rad", receiver),
        _sig("kd", 47, 12, m.kd, "Nm*s/rad", receiver),
        _sig("t_ff", 51, 12, m.torque, "Nm", receiver),
    ]


def reply_signals(m: MotorModel, mux_ids: list[int] | None = None, suffix: str = "") -> list[Signal]:
    """Reply: [0] motor id (Damiao: id low nibble, status high nibble), [1..5] pos 16 / vel 12 / tau 12,
    then by variant: none (katz6), temperature + error (cubemars8), T_mos + T_rotor (damiao8).
    In a multiplexed reply every name carries the joint's suffix (``position_yaw``): a DBC needs unique
    signal names, and `cantools plot` then keeps the joints apart."""
    kw = {"mux_ids": mux_ids}
    x = suffix
    sigs = [
        _sig("position" + x, 15, 16, m.position, "rad", HOST, **kw),
        _sig("velocity" + x, 31, 12, m.velocity, "rad/s", HOST, **kw),
        _sig("torque" + x, 35, 12, m.torque, "Nm", HOST, **kw),
    ]
    if m.reply == "cubemars8":
        sigs += [
            _sig("temperature" + x, 55, 8, None, "degC", HOST, **kw),
            _sig("error" + x, 63, 8, None, "", HOST, **kw),
        ]
    elif m.reply == "damiao8":
        sigs += [
            _sig("t_mos" + x, 48, 8, None, "degC", HOST, big_endian=False, **kw),
            _sig("t_rotor" + x, 56, 8, None, "degC", HOST, big_endian=False, **kw),
        ]
    return sigs


def _id_signals(m: MotorModel, mux: bool) -> list[Signal]:
    if m.reply == "damiao8":
        return [
            _sig("motor_id", 0, 4, None, "", HOST, big_endian=False, mux=mux),
            _sig("status", 4, 4, None, "", HOST, big_endian=False),
        ]
    return [_sig("motor_id", 7, 8, None, "", HOST, mux=mux)]


def build_database(joints: list[tuple[str, MotorModel, int, int]]) -> Database:
    """joints: (name, motor model, can_id, reply_id) per joint."""
    nodes = [n.upper() for n, *_ in joints]
    messages: list[Message] = []
    for name, m, can_id, _ in joints:
        messages.append(
            Message(
                frame_id=can_id,
                name=f"{name.upper()}_CMD",
                length=8,
                signals=command_signals(m, name.upper()),
                senders=[HOST],
                comment=f"MIT-mode command to {name} ({m.name}): {m.description}. Enter / exit motor mode "
                "and set zero are raw FF*7 FC / FD / FE on this id and are not modelled here.",
            )
        )
    by_reply: dict[int, list[tuple[str, MotorModel, int]]] = defaultdict(list)
    for name, m, can_id, reply_id in joints:
        by_reply[reply_id].append((name, m, can_id))
    for reply_id, group in sorted(by_reply.items()):
        if len(group) == 1:
            name, m, _ = group[0]
            sigs = _id_signals(m, mux=False) + reply_signals(m)
            msg_name = f"{name.upper()}_REPLY"
            senders = [name.upper()]
            length = reply_length(m)
            comment = f"MIT-mode reply of {name} ({m.name}, {m.reply})"
        else:
            models = {g[1].reply for g in group}
            if len(models) != 1 or "damiao8" in models:
                raise ValueError(
                    f"joints {[g[0] for g in group]} share reply id {reply_id:#x} with mixed variants"
                )
            m0 = group[0][1]
            sigs = _id_signals(m0, mux=True)
            for name, m, can_id in group:
                sigs += reply_signals(m, mux_ids=[can_id], suffix=f"_{name}")
            msg_name = "MIT_REPLY_" + "_".join(g[0].upper() for g in group)
            senders = [g[0].upper() for g in group]
            length = reply_length(m0)
            comment = "MIT-mode replies sharing one id, multiplexed on the motor id byte"
        messages.append(
            Message(
                frame_id=reply_id,
                name=msg_name,
                length=length,
                signals=sigs,
                senders=senders,
                comment=comment,
            )
        )
    return Database(
        messages=messages, nodes=[Node(n, comment=None) for n in [HOST, *nodes]], version="ndoarm"
    )


def dbc_text(joints: list[tuple[str, MotorModel, int, int]]) -> str:
    return build_database(joints).as_dbc_string()


def shipped_configs(config_dir: Path) -> dict[str, Path]:
    """Shipped parameter sets (configs that extend no other) whose joints have CAN ids: name -> path.
    Configs that extend one (sim, vcan, can0) point at its DBC with ``bus.dbc``."""
    from ndoarm.config import read_yaml

    out = {}
    for p in sorted(config_dir.glob("*.yaml")):
        raw = read_yaml(p) or {}
        if "extends" in raw:
            continue
        joints = raw.get("joints")
        if isinstance(joints, list) and joints and all(isinstance(j, dict) and "can_id" in j for j in joints):
            out[p.stem] = p
    return out


def _repo_configs() -> Path:
    return Path(__file__).resolve().parents[3] / "configs"


def generate_for(config: Path) -> str:
    from ndoarm.config import load_yaml
    from ndoarm.motor import parse_joints

    joints = parse_joints(load_yaml(config).get("joints"))
    return dbc_text([(j.name, j.motor, j.can_id, j.reply_id) for j in joints])


def write_all(dbc_dir: str | Path, config_dir: Path | None = None) -> list[Path]:
    out_dir = Path(dbc_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, cfg in shipped_configs(config_dir or _repo_configs()).items():
        p = out_dir / f"{name}.dbc"
        p.write_bytes(generate_for(cfg).encode())
        written.append(p)
    return written


def check_all(dbc_dir: str | Path, config_dir: Path | None = None) -> list[Path]:
    """The shipped DBC files that differ from what the motor table and joint map generate."""
    stale = []
    for name, cfg in shipped_configs(config_dir or _repo_configs()).items():
        p = Path(dbc_dir) / f"{name}.dbc"
        if not p.exists() or p.read_bytes() != generate_for(cfg).encode():
            stale.append(p)
    return stale


def codec_for_config(config: Path, joints: tuple, dbc: str | Path | None = None, *, fast: bool = True):
    """The codec for a config's joints, from (in this order) an explicit DBC path, the config's
    ``bus.dbc`` (relative to the config file), or the shipped ``dbc/<config name>.dbc``; each is checked
    against the motor table. Without any of them, the DBC is generated in memory from the table."""
    from ndoarm.config import load_yaml
    from ndoarm.motor import Codec

    if dbc is None:
        bus = load_yaml(config).get("bus") or {}
        here = config.resolve().parent
        if isinstance(bus, dict) and bus.get("dbc"):
            dbc = (here / str(bus["dbc"])).resolve()
            if not dbc.exists():  # an installed package: the DBC ships beside the configs
                packaged = Path(__file__).resolve().parents[1] / "data" / dbc.name
                dbc = packaged if packaged.exists() else dbc
        else:
            shipped = here.parent / "dbc" / f"{config.stem}.dbc"
            dbc = shipped if shipped.exists() else None
    if dbc is not None:
        return Codec.from_files(dbc, joints, fast=fast)
    return Codec(build_database([(j.name, j.motor, j.can_id, j.reply_id) for j in joints]), joints, fast=fast)
