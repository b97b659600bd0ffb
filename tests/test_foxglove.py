"""The arm live in Foxglove (issue 27, telemetry/foxglove.py): a WebSocket client of the test's own,
speaking Foxglove's protocol (subprotocol foxglove.sdk.v1: advertise, subscribe, binary message data),
receives the channels, and the transforms are the forward kinematics at the arm's angles. The
kinematics and the URDF are checked pure."""

from __future__ import annotations

import asyncio
import json
import math
import random
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import websockets

from ndoarm.config import ConfigError
from ndoarm.control.kinematics import tip, transforms, urdf
from ndoarm.ipc import Client
from ndoarm.offline.scenario import load_setup
from ndoarm.telemetry.foxglove import parse_foxglove

from .support import Ndod

ROOT = Path(__file__).resolve().parents[1]
PORT = 18765  # CHOSEN: not Foxglove's default, which a user's own server may hold


def _matrix(t, r):
    x, y, z, w = r
    rot = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, t
    return m


def test_the_transforms_chain_to_the_closed_form_tip_and_the_urdf_names_the_joints():
    arm = load_setup("platform").arm
    rng = random.Random(4)
    print("seed 4")
    for _ in range(20):
        q = tuple(rng.uniform(-3, 3) for _ in range(3))
        m = np.eye(4)
        for _, _, t, r in transforms(arm, q):
            m = m @ _matrix(t, r)
        assert np.allclose(m[:3, 3], tip(arm, q), atol=1e-12)
    hanging = tip(arm, (0.0, -math.pi / 2, 0.0))  # q2 from the horizontal: -pi/2 hangs straight down
    assert hanging[2] == pytest.approx(arm.link_lengths[0] - arm.link_lengths[1] - arm.link_lengths[2])
    doc = ET.fromstring(urdf(arm, ("yaw", "shoulder", "elbow"), ((-3, 3), (-1.7, 1.7), (-2.6, 2.6)), "x"))
    joints = {j.get("name"): j for j in doc.iter("joint") if j.get("type") == "revolute"}
    assert list(joints) == ["yaw", "shoulder", "elbow"]
    assert joints["shoulder"].find("limit").get("lower") == "-1.7"
    assert {lk.get("name") for lk in doc.iter("link")} == {"base", "link1", "link2", "link3", "tool"}


def test_a_bad_foxglove_section_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match=r"foxglove\.host: 10\.1\.2\.3 is not loopback"):
        parse_foxglove({"host": "10.1.2.3"})
    with pytest.raises(ConfigError, match=r"foxglove\.port"):
        parse_foxglove({"port": 70000})
    assert parse_foxglove(None) is None and parse_foxglove({}).port == 8765


# --- protobuf, as much of its wire format as FrameTransforms needs ----------------------------------------


def _fields(b: bytes) -> list[tuple[int, object]]:
    out, i = [], 0
    while i < len(b):
        key, i = _varint(b, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            v, i = _varint(b, i)
        elif wire == 1:
            v, i = struct.unpack_from("<d", b, i)[0], i + 8
        elif wire == 2:
            n, i = _varint(b, i)
            v, i = b[i : i + n], i + n
        else:
            raise ValueError(f"wire type {wire}")
        out.append((field, v))
    return out


def _varint(b: bytes, i: int) -> tuple[int, int]:
    v = shift = 0
    while True:
        c = b[i]
        i += 1
        v |= (c & 0x7F) << shift
        shift += 7
        if not c & 0x80:
            return v, i


def _transform(b: bytes) -> tuple[str, str, tuple, tuple]:
    f = dict(_fields(b))
    vec = dict(_fields(f.get(4, b"")))
    quat = dict(_fields(f.get(5, b"")))
    t = tuple(vec.get(k, 0.0) for k in (1, 2, 3))
    r = tuple(quat.get(k, 0.0) for k in (1, 2, 3, 4))
    return f[2].decode(), f[3].decode(), t, r


async def _listen(n_each: int) -> tuple[dict, dict]:
    async with websockets.connect(f"ws://127.0.0.1:{PORT}", subprotocols=["foxglove.sdk.v1"]) as ws:
        chans: dict[str, dict] = {}
        while len(chans) < 4:
            m = json.loads(await asyncio.wait_for(ws.recv(), 30))
            if m["op"] == "advertise":
                chans.update({c["topic"]: c for c in m["channels"]})
        subs = [{"id": i, "channelId": c["id"]} for i, c in enumerate(chans.values())]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        topic = {i: t for i, t in enumerate(chans)}
        got: dict[str, list[bytes]] = {t: [] for t in chans}
        while min(len(v) for v in got.values()) < n_each:
            m = await asyncio.wait_for(ws.recv(), 30)
            if isinstance(m, bytes) and m[0] == 1:  # message data: op, subscription id, time, payload
                got[topic[struct.unpack_from("<I", m, 1)[0]]].append(m[13:])
        return chans, got


def test_a_foxglove_client_receives_the_telemetry_the_urdf_and_the_arms_transforms(tmp_path):
    d = Ndod(tmp_path, yaml=f"foxglove: {{port: {PORT}}}\n")
    try:
        with Client(d.sock) as c:
            c.call("enable")  # HOLD: a reference in force, so a tracking error to plot
        d.wait_state("HOLD")
        chans, got = asyncio.run(_listen(3))
        st = d.status()
        with Client(d.sock) as c:
            stats = c.call("stats")["foxglove"]
    finally:
        d.stop()
    assert chans["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert chans["/ndod/telemetry"]["encoding"] == "json"
    row = json.loads(got["/ndod/telemetry"][-1])
    assert set(row) >= {"k", "q1", "tau1", "q_ref_meas1"}
    robot = ET.fromstring(json.loads(got["/robot_description"][0])["data"])
    assert [j.get("name") for j in robot.iter("joint") if j.get("type") == "revolute"] == [
        j["name"] for j in st["joints"]
    ]
    frames = [_transform(v) for f, v in _fields(got["/tf"][-1]) if f == 1]
    assert [(p, c) for p, c, _, _ in frames] == [
        ("base", "link1"),
        ("link1", "link2"),
        ("link2", "link3"),
        ("link3", "tool"),
    ]
    q = [j["q"] for j in st["joints"]]  # the arm held at rest: the transforms are at its angles
    want = transforms(load_setup("platform").arm, tuple(q))
    for (_, _, t, r), (_, _, t2, r2) in zip(frames, want, strict=True):
        assert np.allclose(t, t2, atol=1e-9) and np.allclose(r, r2, atol=2e-3), (r, r2)
    assert stats["transforms_sent"] > 0 and stats["errors"] == 0
    assert row["e1"] == pytest.approx(row["q1"] - row["q_ref_meas1"])
    assert all(json.loads(m)["state"] == 1.0 for m in got["/ndod/telemetry"][-2:])  # (State.HOLD)
    # the shipped layout asks for what the server sends: its topics, and its plots' fields
    layout = json.loads((ROOT / "configs" / "foxglove-layout.json").read_text())
    panels = layout["configById"]
    asked = {p["value"] for c in panels.values() for p in c.get("paths", [])}
    assert asked and all(a.split(".")[0] in chans and a.split(".")[1] in row for a in asked), asked
    urdf_layer = next(v for v in panels["3D!ndoarm"]["layers"].values() if v["layerId"] == "foxglove.Urdf")
    assert urdf_layer["topic"] in chans and set(panels["3D!ndoarm"]["topics"]) <= set(chans)
