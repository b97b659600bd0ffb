"""Telemetry recordings as ROS 2 messages in MCAP (``ndoctl record FILE.mcap --ros2``): CDR-encoded
messages with their ros2msg schemas, which ``ros2 bag play`` and Foxglove read as a ROS 2 bag.

- ``/joint_states`` sensor_msgs/JointState: the joints' names, the replies' q and qd, the torque sent;
  stamped at the instant q measured (t - T);
- ``/ndod/reference`` sensor_msgs/JointState: the reference the cycle's torque tracks (q_ref, qd_ref);
- ``/ndod/telemetry`` std_msgs/Float64MultiArray: the whole row, its layout's dimension labelled with
  the columns (docs/client.md "Telemetry columns"), so that ``load_ros2_mcap`` gives back every column.

Times: each message's log time (and its header's stamp) is the cycle's on the loop's clock, moved once
onto the system clock when the first row arrives. The same interface as CsvWriter and McapWriter."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.telemetry.ring import COLUMNS, NCOL, with_ref_meas

PERIOD_S = 1e-3  # the loop's period: q measured one period before the row's t
_SEP = "=" * 80 + "\n"
TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
JOINT_STATE = (
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
    + _SEP
    + HEADER
    + _SEP
    + TIME
)
MULTI_ARRAY = (
    "std_msgs/MultiArrayLayout layout\nfloat64[] data\n"
    + _SEP
    + "MSG: std_msgs/MultiArrayLayout\nstd_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n"
    + _SEP
    + "MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride\n"
)
TOPICS = ("/joint_states", "/ndod/reference", "/ndod/telemetry")
_I = {c: i for i, c in enumerate(COLUMNS)}
Q, QD, TAU, QREF, QDREF = ([_I[f"{p}{j}"] for j in (1, 2, 3)] for p in ("q", "qd", "tau", "q_ref", "qd_ref"))


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


class Ros2McapWriter:
    def __init__(self, path: str | Path, joints: list[str]) -> None:
        from mcap_ros2.writer import Writer

        self.path = Path(path)
        self.joints = list(joints)
        self._f = self.path.open("wb")
        self._w = Writer(self._f)
        self._js = self._w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        self._ma = self._w.register_msgdef("std_msgs/msg/Float64MultiArray", MULTI_ARRAY)
        self._layout = {
            "dim": [{"label": ",".join(COLUMNS), "size": NCOL, "stride": NCOL}],
            "data_offset": 0,
        }
        self.rows = 0
        self._epoch: int | None = None  # system clock - loop clock, ns, fixed at the first row

    def _joint_state(self, ns: int, q: list[float], qd: list[float], tau: list[float]) -> dict[str, Any]:
        header = {"stamp": _stamp(ns), "frame_id": ""}
        return {"header": header, "name": self.joints, "position": q, "velocity": qd, "effort": tau}

    def write(self, rows: Any) -> None:
        rows = np.asarray(rows, dtype=float).reshape(-1, NCOL)
        for r in rows:
            t_ns = round(float(r[1]) * 1e9)
            if self._epoch is None:
                self._epoch = time.time_ns() - t_ns
            at = self._epoch + t_ns
            measured = at - int(PERIOD_S * 1e9)
            v = r.tolist()
            seq = int(r[0]) & 0xFFFFFFFF  # (MCAP's sequence is 32 bits: wraps after 49.7 days at 1 kHz)
            w = self._w
            w.write_message(
                TOPICS[0],
                self._js,
                self._joint_state(measured, [v[i] for i in Q], [v[i] for i in QD], [v[i] for i in TAU]),
                log_time=measured,
                publish_time=measured,
                sequence=seq,
            )
            ref = self._joint_state(at, [v[i] for i in QREF], [v[i] for i in QDREF], [])
            w.write_message(TOPICS[1], self._js, ref, log_time=at, publish_time=at, sequence=seq)
            row = {"layout": self._layout, "data": v}
            w.write_message(TOPICS[2], self._ma, row, log_time=at, publish_time=at, sequence=seq)
        self.rows += len(rows)

    def close(self) -> None:
        self._w.finish()
        self._f.close()


def load_ros2_mcap(path: str | Path) -> dict[str, np.ndarray]:
    """The rows of a ROS 2 recording, from its /ndod/telemetry messages (decoded by mcap-ros2-support)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rows = []
    with Path(path).open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=[TOPICS[2]]):
            if msg.layout.dim[0].label.split(",") != list(COLUMNS):
                raise ValueError(f"{path}: {TOPICS[2]}'s columns are not this ndoarm's")
            rows.append(list(msg.data))
    if not rows:
        raise ValueError(f"{path}: no {TOPICS[2]} messages: not an ndod ROS 2 recording")
    a = np.array(rows, dtype=float)
    return with_ref_meas({c: a[:, i] for i, c in enumerate(COLUMNS)})
