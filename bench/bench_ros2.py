"""Does ndod on ROS 2 cost the loop deadlines? (issue 27: >= 99 % with DDS publishing at 1 kHz, a command
stream at 1 kHz and a Foxglove client connected.)

ndod in `clock` pacing with the embedded simulated arm (configs/sim.yaml), enabled. First without a
``ros2:`` section (the baseline), then with one publishing /joint_states at 1 kHz, while two processes of
this bench's own speak DDS on the loopback: one subscribes to /joint_states and counts what arrives, one
publishes /joint_commands at 1 kHz (a 0.05 rad, 0.5 Hz sine on the yaw around the held pose), which ndod
streams to the arm. Once a second: the loop's deadlines run (cycles / (cycles + skipped), from stats),
the JointStates received and the commands accepted. ``--fifo``: the loop at SCHED_FIFO 50 with mlockall (what
configs/can0.yaml asks for; needs root). ``--foxglove``: also the Foxglove server at 50 Hz, and a client
of the bench's own subscribed to all its channels.

Prints per-window figures and the medians (2 shared cores here: a window's tail is hypervisor noise).

    python bench/bench_ros2.py [--windows 10] [--fifo] [--foxglove]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import subprocess
import sys
import threading
import time

from ndoarm.ipc import Client
from ndod_proc import ndod  # bench/ is on sys.path when a bench runs

DOMAIN = 17  # CHOSEN: not the tests' (42)
XML = (
    "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name='lo'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)
PEER = r"""
import json, math, sys, time
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
from ndoarm.ros2 import msgs
role, xml, domain = sys.argv[1], sys.argv[2], int(sys.argv[3])
q0, seconds = json.loads(sys.argv[4]), float(sys.argv[5])
dom = Domain(domain, xml)
dp = DomainParticipant(domain)
qos = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(10))
t_end = time.monotonic() + seconds
n = 0
if role == "sub":
    r = DataReader(dp, Topic(dp, "rt/joint_states", msgs.JointState, qos=qos), qos=Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(5000)))
    while time.monotonic() < t_end:
        n += len(r.take(N=5000))
        print(n, flush=True)
        time.sleep(0.05)
else:
    w = DataWriter(dp, Topic(dp, "rt/joint_commands", msgs.JointState, qos=qos), qos=qos)
    names = ["yaw", "shoulder", "elbow"]
    t0 = time.monotonic()
    nxt = t0
    while time.monotonic() < t_end:
        t = time.monotonic() - t0
        q = [q0[0] + 0.05 * math.sin(math.pi * t), q0[1], q0[2]]
        w.write(msgs.JointState(msgs.Header(msgs.stamp(time.time()), ""), names, q, [], []))
        n += 1
        if n % 100 == 0:
            print(n, flush=True)
        nxt += 0.001
        time.sleep(max(0.0, nxt - time.monotonic()))
"""


FOX = r"""
import asyncio, json, sys, time
import websockets
async def main(port, seconds):
    n = 0
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        chans = {}
        while len(chans) < 4:
            m = json.loads(await ws.recv())
            if m["op"] == "advertise":
                chans.update({c["topic"]: c for c in m["channels"]})
        subs = [{"id": i, "channelId": c["id"]} for i, c in enumerate(chans.values())]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            m = await ws.recv()
            if isinstance(m, bytes):
                n += 1
                if n % 50 == 0:
                    print(n, flush=True)
asyncio.run(main(int(sys.argv[1]), float(sys.argv[2])))
"""
FOX_PORT = 18766  # CHOSEN: not the tests' (18765)


class Peer:
    def __init__(self, role: str, q0: list[float], seconds: float) -> None:
        self.n = 0
        args = [sys.executable, "-c", PEER, role, XML, str(DOMAIN), json.dumps(q0), str(seconds)]
        if role == "foxglove":
            args = [sys.executable, "-c", FOX, str(FOX_PORT), str(seconds)]
        self.p = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            with contextlib.suppress(ValueError):
                self.n = int(line)


def deadlines(a: dict, b: dict) -> float:
    run = b["cycles"] - a["cycles"]
    skipped = b["skipped_cycles"] - a["skipped_cycles"]
    return 100.0 * run / max(1, run + skipped)


def windows(mon: Client, n: int, peers: list[Peer]) -> list[tuple[float, int, list[int]]]:
    rows = []
    for _ in range(n):
        a, pa = mon.call("stats"), [p.n for p in peers]
        time.sleep(1.0)
        b, pb = mon.call("stats"), [p.n for p in peers]
        acc = b.get("ros2", {}).get("commands_accepted", 0) - a.get("ros2", {}).get("commands_accepted", 0)
        rows.append((deadlines(a, b), acc, [y - x for x, y in zip(pa, pb, strict=True)]))
    return rows


def run(extra: str, n: int, with_peers: bool, fox: bool = False) -> tuple[list, dict]:
    with (
        ndod(extra, "--pacing", "clock", prefix="bench-ros2-") as (sock, _tmp),
        Client(sock, timeout=5.0) as mon,
    ):
        mon.call("enable")
        q0 = mon.call("status")["hold_q"]
        peers = [Peer("sub", q0, n + 6.0), Peer("pub", q0, n + 6.0)] if with_peers else []
        peers += [Peer("foxglove", q0, n + 6.0)] if fox else []
        time.sleep(3.0)  # discovery, and the stream begun by the first commands
        rows = windows(mon, n, peers)
        st = mon.call("stats")
        for p in peers:
            p.p.wait(30)
        return rows, st.get("ros2", {})


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=int, default=10)
    ap.add_argument("--fifo", action="store_true", help="the loop at SCHED_FIFO 50 + mlockall (root)")
    ap.add_argument("--foxglove", action="store_true", help="and a Foxglove client on ndod's server")
    a = ap.parse_args()
    rt = "timing: {rt: {sched_fifo_priority: 50, mlockall: true}}\n" if a.fifo else ""
    base, _ = run(rt, a.windows, False)
    ros2 = f"ros2: {{domain_id: {DOMAIN}, rate_hz: 1000, commands: true}}\n"
    if a.foxglove:
        ros2 += f"foxglove: {{port: {FOX_PORT}, rate_hz: 50}}\n"
    rows, counters = run(rt + ros2, a.windows, True, a.foxglove)
    sched = "SCHED_FIFO 50 + mlockall" if a.fifo else "SCHED_OTHER"
    print(f"ndod --pacing clock, configs/sim.yaml, {sched}, enabled (HOLD, then STREAMING from commands)")
    heads = f"{'deadlines %':>12} {'JointStates/s':>14} {'commands sent/s':>16} {'accepted/s':>11}"
    print(f"\n{'window':>6} {heads} {'Foxglove msgs/s':>16}")
    for i, (pct, acc, (got, sent, *fox)) in enumerate(rows):
        fx = fox[0] if fox else 0
        print(f"{i + 1:>6} {pct:>12.2f} {got:>14d} {sent:>16d} {acc:>11d} {fx:>16d}")
    med_b = statistics.median(r[0] for r in base)
    med = statistics.median(r[0] for r in rows)
    print(f"\nbaseline (no ros2 section), median of {len(base)} windows: {med_b:.2f} % deadlines")
    print(
        f"ros2 at 1 kHz + a subscriber + 1 kHz commands{' + a Foxglove client' if a.foxglove else ''},"
        f" median of {len(rows)} windows: {med:.2f} % deadlines"
    )
    print(f"  windows >= 99 %: {sum(r[0] >= 99.0 for r in rows)} of {len(rows)}")
    print(f"  JointStates received/s: median {statistics.median(r[2][0] for r in rows):.0f}")
    print(
        f"  commands sent/s: median {statistics.median(r[2][1] for r in rows):.0f}, accepted/s by ndod:"
        f" median {statistics.median(r[1] for r in rows):.0f}"
    )
    print(f"  ndod's ros2 counters at the end: {counters}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
