"""Does a setpoint flood, with idle connections held, cost the loop deadlines? (issue 23, finding 5)

ndod in `clock` pacing with the embedded simulated arm (configs/sim.yaml), enabled, then STREAMING. Two
client processes flood setpoints on one connection each (pipelined, up to PIPELINE unanswered: the server
always has one waiting), both following the same slow curve around the held pose (0.1 rad sine on the
yaw, 0.5 Hz); 36 connections that send nothing are held (re-opened once a second when the server closed
them to make room). Once a second: the loop's own counters (deadlines run = cycles / (cycles + skipped)),
the setpoints answered accepted / refused, the setpoints forwarded to the loop (stats), and a `status`
from a fresh connection, as ndoctl makes one.

Prints per-window figures and their medians (2 shared cores here: the hypervisor freezes whole for
5-190 ms now and then, so a window's tail is noise; the medians are the figures). Target (issue 23):
>= 99 % of deadlines between freezes, status answered, at most one setpoint per loop period forwarded.

``--fifo``: the loop at SCHED_FIFO 50 with mlockall (what configs/can0.yaml asks for; needs root).
Works against an older tree too (PYTHONPATH=<tree>/src): missing stats fields print as "-".
"""

from __future__ import annotations

import contextlib
import json
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

from ndoarm.ipc import Client, IpcError
from ndod_proc import ndod  # bench/ is on sys.path when a bench runs

IDLE = 36
PIPELINE = 200  # unanswered setpoints a flooder keeps in flight
WINDOWS = 15  # one-second windows under the flood
FLOODER = r"""
import json, math, sys, threading, time
from ndoarm.ipc import Client
path, q0, t0, seconds = sys.argv[1], json.loads(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
c = Client(path).connect()
s = c.sock
room = threading.Semaphore(int(sys.argv[5]))
counts = {"accepted": 0}
def reader():
    buf = b""
    while True:
        try:
            chunk = s.recv(1 << 16)
        except OSError:
            return
        if not chunk:
            return
        buf += chunk
        *lines, buf = buf.split(b"\n")
        for line in lines:
            r = json.loads(line)
            k = "accepted" if r.get("ok") else r["error"]["code"]
            counts[k] = counts.get(k, 0) + 1
            room.release()
threading.Thread(target=reader, daemon=True).start()
def report():
    while True:
        print(json.dumps(counts), flush=True)
        time.sleep(0.1)
threading.Thread(target=report, daemon=True).start()
t_end = time.monotonic() + seconds
while time.monotonic() < t_end:
    room.acquire()
    t = time.monotonic() - t0
    q = [q0[0] + 0.1 * math.sin(math.pi * t), q0[1], q0[2]]
    s.sendall((json.dumps({"cmd": "setpoint", "args": {"q": q}}) + "\n").encode())
time.sleep(0.3)
print(json.dumps(counts), flush=True)
"""


class Flooder:
    def __init__(self, sock: Path, q0: list[float], t0: float, seconds: float) -> None:
        self.counts: dict[str, int] = {}
        self.p = subprocess.Popen(
            [sys.executable, "-c", FLOODER, str(sock), json.dumps(q0), repr(t0), str(seconds), str(PIPELINE)],
            stdout=subprocess.PIPE,
            text=True,
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.p.stdout is not None
        for line in self.p.stdout:
            with contextlib.suppress(ValueError):
                self.counts = json.loads(line)


class Idle:
    """IDLE connections that send nothing; ``refill`` re-opens those the server closed."""

    def __init__(self, sock: Path) -> None:
        self.sock = sock
        self.held: list[socket.socket] = []
        self.closed = 0
        self.refill()

    def refill(self) -> None:
        alive = []
        for s in self.held:
            try:
                s.setblocking(False)
                s.recv(4096)  # a line saying why, or the end: either way the server closed it
            except BlockingIOError:
                alive.append(s)
                continue
            except OSError:
                pass
            s.close()
            self.closed += 1
        while len(alive) < IDLE:
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.connect(str(self.sock))
            alive.append(s)
        self.held = alive

    def close(self) -> None:
        for s in self.held:
            s.close()


def status_ok(sock: Path) -> bool:
    try:
        with Client(sock, timeout=5.0) as c:
            return c.call("status")["state"] in ("STREAMING", "HOLD", "STOPPING")
    except IpcError:
        return False


def deadlines(a: dict, b: dict) -> float:
    run = b["cycles"] - a["cycles"]
    skipped = b["skipped_cycles"] - a["skipped_cycles"]
    return 100.0 * run / max(1, run + skipped)


def main() -> int:
    fifo = "--fifo" in sys.argv  # the loop at SCHED_FIFO 50 with mlockall, as configs/can0.yaml asks
    rt = "timing: {rt: {sched_fifo_priority: 50, mlockall: true}}\n" if fifo else ""
    with ndod(rt, "--pacing", "clock", prefix="bench-flood-") as (sock, _tmp):
        with Client(sock) as c:
            c.call("enable")
            st = c.call("status")
            q0 = st["hold_q"]
        sched = "SCHED_FIFO 50 + mlockall" if fifo else "SCHED_OTHER"
        missing = st.get("rt", {}).get("missing") or "none"
        print(f"ndod --pacing clock, configs/sim.yaml, {sched} (missing grants: {missing})")
        print(f"HOLD at {[round(x, 4) for x in q0]}")
        with Client(sock, timeout=5.0) as mon:  # one monitoring connection, kept
            base = []
            for _ in range(5):
                a = mon.call("stats")
                time.sleep(1.0)
                base.append(deadlines(a, mon.call("stats")))
            run_flood(sock, mon, q0, base)
    return 0


def run_flood(sock: Path, mon: Client, q0: list[float], base: list[float]) -> None:
    t0 = time.monotonic()
    flooders = [Flooder(sock, q0, t0, WINDOWS + 4.0) for _ in range(2)]
    time.sleep(0.5)  # both connected (before the idle ones, as a client already streaming would be)
    idle = Idle(sock)
    time.sleep(max(0.0, 1.0 - (time.monotonic() - t0) % 2.0))  # the curve is at q0 now: begin there
    mon.call("stream_begin")
    time.sleep(1.5)
    rows = []
    for _ in range(WINDOWS):
        a, ca = mon.call("stats"), [dict(f.counts) for f in flooders]
        time.sleep(1.0)
        b, cb = mon.call("stats"), [dict(f.counts) for f in flooders]
        ok = status_ok(sock)
        idle.refill()
        acc = sum(y.get("accepted", 0) - x.get("accepted", 0) for x, y in zip(ca, cb, strict=True))
        fw = b.get("setpoints_forwarded")
        fwd = None if fw is None else fw - a["setpoints_forwarded"]
        rows.append((deadlines(a, b), acc, fwd, b["skipped_cycles"] - a["skipped_cycles"], ok))
    state = mon.call("status")["state"]
    with contextlib.suppress(IpcError):
        mon.call("stream_end")
    for f in flooders:
        f.p.wait(30)
    idle.close()
    heads = f"{'deadlines %':>12} {'skipped':>8} {'accepted/s':>11} {'forwarded/s':>12} {'status':>7}"
    print(f"\n{'window':>6} {heads}")
    for i, (pct, acc, fwd, sk, ok) in enumerate(rows):
        fs = "-" if fwd is None else str(fwd)
        print(f"{i + 1:>6} {pct:>12.2f} {sk:>8d} {acc:>11d} {fs:>12} {'ok' if ok else 'BUSY':>7}")
    fwds = [r[2] for r in rows if r[2] is not None]
    med = statistics.median(base)
    print(f"\nbaseline (HOLD, no clients), median of {len(base)} windows: {med:.2f} % deadlines")
    med = statistics.median(r[0] for r in rows)
    print(f"flood + {IDLE} idle, median of {len(rows)} windows: {med:.2f} % deadlines")
    print(f"  windows >= 99 %: {sum(r[0] >= 99.0 for r in rows)} of {len(rows)}")
    print(f"  accepted setpoints/s (both clients): median {statistics.median(r[1] for r in rows):.0f}")
    if fwds:
        print(f"  forwarded to the loop/s: median {statistics.median(fwds):.0f}, max {max(fwds)}")
    print(f"  status from a fresh connection answered: {sum(r[4] for r in rows)} of {len(rows)}")
    print(f"  idle connections the server closed to make room: {idle.closed}")
    totals = [f.counts for f in flooders]
    print(f"  flooders' answers: {totals}")
    print(f"  state at the end of the flood: {state}")


if __name__ == "__main__":
    sys.exit(main())
