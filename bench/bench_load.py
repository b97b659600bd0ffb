"""Loading a trajectory at the bound: 300,000 waypoint rows (daemon/plans.py MAX_WAYPOINTS) at full
precision, end to end (issue 23, finding 6), and what the framing itself costs.

1. ``ndoctl load`` of a 300,000-row CSV (t,q1,q2,q3, repr floats) against ndod (configs/sim.yaml): wall
   time, ndoctl's peak RSS, the service process's peak RSS before and after.
2. In this process, the same rows as the service process would decode them: one JSON line (the old
   framing, which would need a line of ~22 MB) against the binary body (float64 rows): time and the
   peak of Python allocations (tracemalloc).

Figures, not pass/fail; one run each, this machine's noise included.
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from ndoarm.ipc import MAX_WAYPOINTS
from ndod_proc import BIN, ndod  # bench/ is on sys.path when a bench runs


def csv(path: Path, n: int) -> Path:
    with path.open("w") as f:
        f.write("t,q1,q2,q3\n")
        for k in range(n):
            t = k / 1000.0
            q = (0.2 * math.sin(0.05 * t), -1.2 + 0.1 * math.sin(0.03 * t), 0.1 * math.sin(0.02 * t))
            f.write(f"{t!r},{q[0]!r},{q[1]!r},{q[2]!r}\n")
    return path


def hwm_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return -1


def service_pid(sock: Path) -> int:
    out = subprocess.run(["fuser", str(sock)], capture_output=True, text=True)
    pids = [int(x) for x in out.stdout.split()]
    return max(pids) if pids else -1  # the service process (forked after the loop's) holds the socket


def end_to_end(tmp: Path, sock: Path) -> None:
    f = csv(tmp / "bound.csv", MAX_WAYPOINTS)
    print(f"CSV: {MAX_WAYPOINTS} rows, {f.stat().st_size / 1e6:.1f} MB")
    svc = service_pid(sock)
    before = hwm_kb(svc) if svc > 0 else -1
    t0 = time.monotonic()
    p = subprocess.run(
        [str(BIN / "ndoctl"), "load", str(f), "--json", "--socket", str(sock)], capture_output=True, text=True
    )
    dt = time.monotonic() - t0
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    res = json.loads(p.stdout) if p.stdout.strip() else {"ok": False, "error": p.stderr[-300:]}
    print(f"ndoctl load: {'ok' if res.get('ok') else res} in {dt:.1f} s")
    if res.get("ok"):
        r = res["result"]
        print(f"  {r['samples']} samples, {r['duration_s']:.3f} s, stop appended {r['stop_appended_s']}")
    print(f"  ndoctl peak RSS {rss / 1024:.0f} MB")
    if svc > 0:
        print(f"  service process peak RSS {before / 1024:.0f} -> {hwm_kb(svc) / 1024:.0f} MB")


def framing() -> None:
    n = MAX_WAYPOINTS
    t = np.arange(n) / 1000.0
    q = np.stack([0.2 * np.sin(0.05 * t), -1.2 + 0.1 * np.sin(0.03 * t), 0.1 * np.sin(0.02 * t)], axis=1)
    line = json.dumps({"cmd": "load", "args": {"name": "x", "t": t.tolist(), "q": q.tolist()}}).encode()
    body = np.ascontiguousarray(np.hstack([t[:, None], q]), dtype="<f8").tobytes()
    from ndoarm.daemon.plans import waypoints_from_request

    tracemalloc.start()
    t0 = time.perf_counter()
    wp = waypoints_from_request(json.loads(line)["args"])
    dj = time.perf_counter() - t0
    pj = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    tracemalloc.start()
    t0 = time.perf_counter()
    a = np.frombuffer(bytearray(body), dtype="<f8").reshape(n, 4)
    db = time.perf_counter() - t0
    pb = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert np.array_equal(a[:, 1:4], wp.q)
    print(f"\ndecoding {n} rows in the service process (t, q):")
    print(f"  JSON line  {len(line) / 1e6:5.1f} MB: {dj * 1e3:7.0f} ms, peak {pj / 1e6:5.0f} MB allocated")
    print(f"  binary     {len(body) / 1e6:5.1f} MB: {db * 1e3:7.1f} ms, peak {pb / 1e6:5.0f} MB allocated")


def main() -> int:
    with ndod("", prefix="bench-load-") as (sock, tmp):
        end_to_end(tmp, sock)
    framing()
    return 0


if __name__ == "__main__":
    sys.exit(main())
