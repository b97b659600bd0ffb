"""How long `ndoctl status` takes, start to answer, as an operator types it (issue 14: <= 150 ms median
here). ndod runs the embedded simulated arm; ndoctl finds its socket both ways: from the config (what
people type) and with --socket. Prints median and p90 of N runs each, and the import share.

    .venv/bin/python bench/bench_ctl_status.py [N]
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

from ndod_proc import BIN, ndod

TARGET_S = 0.150


def _times(argv: list[str], n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        p = subprocess.run(argv, capture_output=True, text=True)
        out.append(time.perf_counter() - t0)
        if p.returncode != 0:
            raise SystemExit(f"{' '.join(argv)} -> {p.returncode}: {p.stderr}")
    return out


def _show(name: str, xs: list[float]) -> float:
    xs = sorted(xs)
    med = statistics.median(xs)
    p90 = xs[int(0.9 * (len(xs) - 1))]
    print(f"{name:<44} median {med * 1e3:6.1f} ms   p90 {p90 * 1e3:6.1f} ms   ({len(xs)} runs)")
    return med


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    py = _times([sys.executable, "-c", "pass"], n)
    with ndod("") as (sock, tmp):
        cfg = tmp / "bench.yaml"
        # the config's socket: point it at this daemon's (ipc.socket), as an installed config names it
        cfg.write_text(cfg.read_text() + f"ipc: {{socket: {sock}}}\n")
        by_config = _times([str(BIN / "ndoctl"), "status", "--config", str(cfg)], n)
        by_socket = _times([str(BIN / "ndoctl"), "status", "--socket", str(sock)], n)
    _show("python -c pass (the interpreter alone)", py)
    med = _show("ndoctl status --config FILE", by_config)
    _show("ndoctl status --socket PATH", by_socket)
    verdict = "met" if med <= TARGET_S else "MISSED"
    print(f"target: median <= {TARGET_S * 1e3:.0f} ms (ndoctl status --config): {verdict}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    sys.exit(main())
