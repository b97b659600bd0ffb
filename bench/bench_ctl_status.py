"""How long `ndoctl status` takes, start to answer, as an operator types it (issue 14: <= 150 ms median
here), and how long ndod takes from exec to its first answer on the control socket (its start-up: the
imports, the config and its schema, the embedded arm, the socket). ndod runs the embedded simulated arm;
ndoctl finds its socket both ways: from the config (what people type) and with --socket. Prints median
and p90 of N runs each.

With ``--against TREE`` (another checkout, e.g. ``git worktree add /tmp/base COMMIT``) every figure is
measured for both trees in one run, alternating, and the differences printed (issue 24: the schema may
cost ndoctl status and ndod's start-up at most 50 ms).

    .venv/bin/python bench/bench_ctl_status.py [N] [--against TREE]
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ndod_proc import ROOT, ndod

TARGET_S = 0.150
SCHEMA_BUDGET_S = 0.050


def _env(tree: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(tree / "src")}


def _run(argv: list[str], tree: Path) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(argv, capture_output=True, text=True, env=_env(tree))
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} -> {p.returncode}: {p.stderr}")
    return dt


def _status_answers(sock: Path) -> bool:
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(1.0)
            s.connect(str(sock))
            s.sendall(b'{"cmd": "ping"}\n')
            return b'"ok": true' in s.recv(4096)
    except OSError:
        return False


def _startup(tree: Path) -> float:
    """exec to the first answer on the socket (polled every 2 ms), for the tree's ndod."""
    tmp = Path(tempfile.mkdtemp(prefix="bench-start-"))
    sock = tmp / "ndod.sock"
    cfg = tmp / "bench.yaml"
    cfg.write_text(f"extends: {tree / 'configs' / 'sim.yaml'}\n")
    t0 = time.perf_counter()
    d = subprocess.Popen(
        [sys.executable, "-m", "ndoarm.daemon.main", "--config", str(cfg), "--socket", str(sock)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=_env(tree),
    )
    try:
        while not _status_answers(sock):
            if d.poll() is not None:
                raise SystemExit(f"ndod of {tree} exited {d.returncode} before it answered")
            time.sleep(0.002)
        return time.perf_counter() - t0
    finally:
        d.terminate()
        try:
            d.wait(30)
        except subprocess.TimeoutExpired:  # not this bench's question; say so and go on
            print(f"note: ndod of {tree} did not exit within 30 s of SIGTERM (killed)")
            d.kill()
            d.wait()


def _show(name: str, xs: list[float]) -> float:
    xs = sorted(xs)
    med = statistics.median(xs)
    p90 = xs[int(0.9 * (len(xs) - 1))]
    print(f"{name:<52} median {med * 1e3:7.1f} ms   p90 {p90 * 1e3:7.1f} ms   ({len(xs)} runs)")
    return med


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", nargs="?", type=int, default=20)
    ap.add_argument("--against", type=Path, help="another checkout, measured alternately in the same run")
    a = ap.parse_args()
    trees = [("this tree", ROOT)] + (
        [("against " + str(a.against), a.against.resolve())] if a.against else []
    )
    py = [_run([sys.executable, "-c", "pass"], ROOT) for _ in range(a.n)]
    res: dict[str, dict[str, list[float]]] = {
        name: {"config": [], "socket": [], "start": []} for name, _ in trees
    }
    with ndod("") as (sock, tmp):
        cfg = tmp / "bench.yaml"
        # the config's socket: point it at this daemon's (ipc.socket), as an installed config names it
        cfg.write_text(cfg.read_text() + f"ipc: {{socket: {sock}}}\n")
        for _ in range(a.n):
            for name, tree in trees:  # alternating: a drift of the machine falls on both
                ctl = [sys.executable, "-m", "ndoarm.cli", "status"]
                res[name]["config"].append(_run([*ctl, "--config", str(cfg)], tree))
                res[name]["socket"].append(_run([*ctl, "--socket", str(sock)], tree))
    for _ in range(max(3, a.n // 4)):
        for name, tree in trees:
            res[name]["start"].append(_startup(tree))
    _show("python -c pass (the interpreter alone)", py)
    med: dict[str, dict[str, float]] = {}
    for name, _ in trees:
        med[name] = {
            "config": _show(f"{name}: ndoctl status --config FILE", res[name]["config"]),
            "socket": _show(f"{name}: ndoctl status --socket PATH", res[name]["socket"]),
            "start": _show(f"{name}: ndod exec to first answer", res[name]["start"]),
        }
    this = med["this tree"]
    verdict = "met" if this["config"] <= TARGET_S else "MISSED"
    print(f"target: median <= {TARGET_S * 1e3:.0f} ms (ndoctl status --config): {verdict}")
    if a.against:
        other = med[trees[1][0]]
        for k, what in (
            ("config", "ndoctl status --config"),
            ("socket", "ndoctl status --socket"),
            ("start", "ndod start-up"),
        ):
            d = this[k] - other[k]
            ok = "met" if d <= SCHEMA_BUDGET_S else "MISSED"
            print(
                f"{what:<28} this - against: {d * 1e3:+7.1f} ms (budget +{SCHEMA_BUDGET_S * 1e3:.0f}): {ok}"
            )
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    sys.exit(main())
