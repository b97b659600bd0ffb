"""Does anything a client does cost the loop deadlines? (issue 10, items 5 and 7)

ndod in `clock` pacing with the embedded simulated arm (configs/sim.yaml), holding; per window, the share
of deadlines the loop ran (cycles / (cycles + skipped)) from its own counters, while:
  idle      nothing else happens (the hypervisor's own noise: the baseline)
  load      `ndoctl load` of a valid 240 s trajectory (20 Hz rows), sampled to 240,001 samples
  flood     4 clients calling status back to back, and one pipelining 20,000 status requests unread
Then e-stop latency with 50 idle clients connected (median and max of 10, enable -> estop -> reset).
``--fifo``: the loop at SCHED_FIFO 50 with mlockall (what configs/can0.yaml asks for; needs root).

Works against any ndod that has `ndoctl load FILE` and `status` (run it with PYTHONPATH=<old>/src to
measure an older tree in the same session). Figures, not pass/fail.  Target (issue 10): >= 99 %.
"""

from __future__ import annotations

import contextlib
import math
import socket
import sys
import threading
import time
from pathlib import Path

from ndoarm.ipc import Client, IpcError
from ndod_proc import ctl, ndod  # bench/ is on sys.path when a bench runs


def stats(sock: Path) -> dict:
    return ctl(sock, "stats")["result"]


def window(sock: Path, work) -> tuple[float, float, int]:
    a = stats(sock)
    t0 = time.monotonic()
    work()
    dt = time.monotonic() - t0
    b = stats(sock)
    run = b["cycles"] - a["cycles"]
    skipped = b["skipped_cycles"] - a["skipped_cycles"]
    return 100.0 * run / max(1, run + skipped), dt, skipped


def flood(sock: Path, seconds: float) -> None:
    stop = threading.Event()

    def caller() -> None:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(str(sock))
        f = s.makefile("rwb")
        while not stop.is_set():
            f.write(b'{"cmd": "status"}\n')
            f.flush()
            if not f.readline():
                return
        s.close()

    def pipeliner() -> None:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(str(sock))
        s.settimeout(seconds + 5)
        with contextlib.suppress(OSError):
            s.sendall(b'{"cmd": "status"}\n' * 20_000)
        stop.wait()
        s.close()

    threads = [threading.Thread(target=caller, daemon=True) for _ in range(4)]
    threads.append(threading.Thread(target=pipeliner, daemon=True))
    for t in threads:
        t.start()
    time.sleep(seconds)
    stop.set()
    for t in threads:
        t.join(5)


def main() -> int:
    fifo = "--fifo" in sys.argv  # the loop at SCHED_FIFO 50 with mlockall, as configs/can0.yaml asks
    rt = "timing: {rt: {sched_fifo_priority: 50, mlockall: true}}\n" if fifo else ""
    print(f"scheduler: {'SCHED_FIFO 50 + mlockall' if fifo else 'SCHED_OTHER (configs/sim.yaml)'}")
    # the embedded arm integrates (10 kHz RK4) inside the loop's send: ~450 us of every cycle that a real
    # arm does not cost, so deadlines are missed in hypervisor hiccups that a lighter cycle rides out:
    # compare each window with the idle one of the same run
    with ndod(rt, "--pacing", "clock", prefix="bench-iso-") as (sock, tmp):
        run_windows(sock, tmp)
    return 0


def run_windows(sock: Path, tmp: Path) -> None:
    csv = tmp / "long240.csv"
    with csv.open("w") as f:
        f.write("t,q1,q2,q3\n")
        for k in range(4_801):  # 20 Hz rows (a 1 kHz CSV with 6 decimals is refused: issue 13)
            t = k / 20
            f.write(f"{t:.3f},{0.2 * math.sin(0.5 * t):.6f},{-1.2 + 0.1 * math.sin(0.3 * t):.6f},0\n")
    time.sleep(1.0)
    print(ctl(sock, "enable").get("ok") and "enabled (HOLD), clock pacing, embedded arm")
    rows = []
    rows.append(("idle, 3 s", *window(sock, lambda: time.sleep(3.0))))
    res: dict = {}
    rows.append(("load 240 s trajectory", *window(sock, lambda: res.update(ctl(sock, "load", str(csv))))))
    print("load:", "ok" if res.get("ok") else res.get("error", {}).get("message", "")[:200])
    rows.append(("status flood, 3 s", *window(sock, lambda: flood(sock, 3.0))))
    print(f"\n{'window':<24} {'deadlines run %':>16} {'seconds':>8} {'skipped':>8}")
    for name, pct, dt, skipped in rows:
        print(f"{name:<24} {pct:>16.2f} {dt:>8.2f} {skipped:>8d}")
    idle = []
    for _ in range(50):
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(str(sock))
        idle.append(s)
    lat = []
    for _ in range(10):
        ctl(sock, "reset")
        ctl(sock, "enable")
        t0 = time.monotonic()
        try:
            with Client(sock) as c:  # a fresh connection, as ndoctl makes
                c.call("estop")
            lat.append((time.monotonic() - t0) * 1e3)
        except IpcError:
            lat.append(math.inf)
    lat.sort()
    ok = sum(math.isfinite(x) for x in lat)
    print(f"\nestop with 50 idle clients (connect + answer): median {lat[5]:.1f} ms, max {lat[-1]:.1f} ms")
    print(f"  ({ok}/10 answered; the ndoctl process adds its own start-up, ~0.2-0.4 s here)")
    for s in idle:
        s.close()
    time.sleep(0.3)
    s0 = stats(sock)
    co = s0["compute"]
    print(f"loop compute over the run: median {co['median_us']:.0f} us, p99 {co['p99_us']:.0f} us")
    st = ctl(sock, "status").get("result", {})
    print(f"daemon state at the end: {st.get('state')} {st.get('fault', '')}")


if __name__ == "__main__":
    sys.exit(main())
