"""The arm live in Foxglove: the Foxglove SDK's WebSocket server, in ndod's service process (never on the
loop's interpreter), fed from the telemetry ring. Opt-in (``foxglove:``), on loopback unless
``allow_remote``. Channels:

- ``/ndod/telemetry``: each row (decimated to ``rate_hz``) as JSON, the recordings' columns and the
  tracking error e1..e3 (``telemetry_row``);
- ``/tf``: foxglove.FrameTransforms of the arm's frames (control/kinematics.py) at the measured angles;
- ``/robot_description``: the arm's URDF (std_msgs/String's shape, ``data``), generated from the config,
  sent once a second for a panel that subscribes late;
- ``/ndod/arm``: foxglove.SceneUpdate, the links drawn as cylinders in their frames (needs no URDF).

Opening configs/foxglove-layout.json in Foxglove shows the arm, the tracking errors and the torques.
The server's own threads are the SDK's (Rust); this module's thread builds the messages."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from typing import Annotated, Any

from ndoarm.config import Key, load
from ndoarm.control.kinematics import ROD_RADIUS, transforms, urdf
from ndoarm.control.model import ArmParams
from ndoarm.telemetry.live import LOOP_RATE_HZ, check_host
from ndoarm.telemetry.mcapfile import SCHEMA
from ndoarm.telemetry.ring import COLUMNS, Ring

_I = {c: i for i, c in enumerate(COLUMNS)}
Q = [_I[f"q{j}"] for j in (1, 2, 3)]
STRING_SCHEMA = {"type": "object", "properties": {"data": {"type": "string"}}}


@dataclass(frozen=True, slots=True)
class FoxgloveConfig:
    """``foxglove``: the Foxglove WebSocket server (docs/ros2.md, "Foxglove")."""

    host: Annotated[
        str, Key("the address it listens on (an IP address); loopback unless allow_remote", expect="an IP")
    ] = "127.0.0.1"
    port: Annotated[int, Key("its TCP port (8765: Foxglove's default)", "", 1, 65535)] = 8765
    rate_hz: Annotated[
        float,
        Key("rows and transforms sent per second (CHOSEN: smooth in Foxglove)", "Hz", 1.0, LOOP_RATE_HZ),
    ] = 50.0
    allow_remote: Annotated[bool, Key("listen on an address that is not loopback")] = False

    def __post_init__(self) -> None:
        check_host(self.host, self.allow_remote, "to listen there")


def parse_foxglove(d: Any, path: str = "foxglove") -> FoxgloveConfig | None:
    return None if d is None else load(FoxgloveConfig, d, path)


def telemetry_row(v: list[float]) -> dict[str, float | None]:
    """A ring row as the JSON message: the columns, and e1..e3 = q - q_ref_meas, the tracking error at
    q's instant (what the layout plots; Foxglove's plots do not subtract). JSON has no NaN: null."""
    row = dict(zip(COLUMNS, v, strict=True))
    for j in (1, 2, 3):
        row[f"e{j}"] = row[f"q{j}"] - row[f"q_ref_meas{j}"]
    return {c: (x if x == x else None) for c, x in row.items()}


class FoxgloveStream:
    def __init__(
        self, cfg: FoxgloveConfig, ring: Ring, arm: ArmParams, names: tuple[str, ...], limits: Any
    ) -> None:
        self.cfg, self.ring, self.arm, self.names = cfg, ring, arm, names
        self.urdf = urdf(arm, names, limits, "ndoarm")
        self.step = max(1, round(LOOP_RATE_HZ / cfg.rate_hz))
        self.counters = {"rows_sent": 0, "transforms_sent": 0, "ring_lost": 0, "errors": 0}
        self.server: Any = None

    def open(self) -> None:
        import foxglove

        c = self.cfg
        self.server = foxglove.start_server(name="ndod", host=c.host, port=c.port)
        props = {**SCHEMA["properties"], **{f"e{j}": {"type": ["number", "null"]} for j in (1, 2, 3)}}
        self.ch_rows = foxglove.Channel("/ndod/telemetry", schema={**SCHEMA, "properties": props})
        self.ch_urdf = foxglove.Channel(
            "/robot_description",
            schema=foxglove.Schema(
                name="std_msgs/msg/String", encoding="jsonschema", data=json.dumps(STRING_SCHEMA).encode()
            ),
            message_encoding="json",
        )
        from foxglove.channels import FrameTransformsChannel, SceneUpdateChannel

        self.ch_tf = FrameTransformsChannel("/tf")
        self.ch_scene = SceneUpdateChannel("/ndod/arm")

    def frame_transforms(self, q: tuple[float, float, float], ns: int) -> Any:
        from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3

        ts = Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)
        return FrameTransforms(
            transforms=[
                FrameTransform(
                    timestamp=ts,
                    parent_frame_id=parent,
                    child_frame_id=child,
                    translation=Vector3(x=t[0], y=t[1], z=t[2]),
                    rotation=Quaternion(x=r[0], y=r[1], z=r[2], w=r[3]),
                )
                for parent, child, t, r in transforms(self.arm, q)
            ]
        )

    def scene(self) -> Any:
        """The links as cylinders in their own frames (their pose follows /tf)."""
        from foxglove.messages import (
            Color,
            CylinderPrimitive,
            Pose,
            Quaternion,
            SceneEntity,
            SceneUpdate,
            Vector3,
        )

        l1, l2, l3 = self.arm.link_lengths
        d = 2 * ROD_RADIUS
        along_x = Quaternion(x=0.0, y=0.7071068, z=0.0, w=0.7071068)  # the cylinder's z onto the link's x
        upright = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        ents = []
        for frame, length, rot, centre in (
            ("link1", max(l1, 1e-3), upright, Vector3(x=0.0, y=0.0, z=l1 / 2)),
            ("link2", l2, along_x, Vector3(x=l2 / 2, y=0.0, z=0.0)),
            ("link3", l3, along_x, Vector3(x=l3 / 2, y=0.0, z=0.0)),
        ):
            cyl = CylinderPrimitive(
                pose=Pose(position=centre, orientation=rot),
                size=Vector3(x=d, y=d, z=length),
                bottom_scale=1.0,
                top_scale=1.0,
                color=Color(r=0.2, g=0.5, b=0.9, a=1.0),
            )
            ents.append(SceneEntity(frame_id=frame, id=frame, cylinders=[cyl]))
        return SceneUpdate(entities=ents)

    def run(self, stop: threading.Event) -> None:
        nxt = self.ring.count
        period = max(0.005, 1.0 / self.cfg.rate_hz)
        last_static = 0.0
        while not stop.wait(period):
            try:
                now = time.monotonic()
                if now - last_static >= 1.0:  # for a panel that subscribed late
                    self.ch_urdf.log(json.dumps({"data": self.urdf}))
                    self.ch_scene.log(self.scene())
                    last_static = now
                rows, nxt, lost = self.ring.read(nxt)
                self.counters["ring_lost"] += int(lost)
                picked = [r for r in rows if int(r[0]) % self.step == 0]
                for r in picked:
                    self.ch_rows.log(json.dumps(telemetry_row(r.tolist())))
                    self.counters["rows_sent"] += 1
                if len(rows):
                    last = rows[-1]
                    q = (float(last[Q[0]]), float(last[Q[1]]), float(last[Q[2]]))
                    self.ch_tf.log(self.frame_transforms(q, time.time_ns()))
                    self.counters["transforms_sent"] += 1
            except Exception:  # a message the SDK refused: counted, the stream goes on
                self.counters["errors"] += 1

    def start(self, stop: threading.Event) -> None:
        self.open()
        threading.Thread(target=self.run, args=(stop,), name="ndod-foxglove", daemon=True).start()


__all__ = ["FoxgloveConfig", "FoxgloveStream", "parse_foxglove"]
