"""This tree against another (an older commit's worktree), alternately, in fresh subprocesses: (a) the
NDO-BGFTSMC controller step of bench/bench_controller.py and (b) the canned cycle of bench/bench_loop.py
(``isolated``: the whole cycle in HOLD, canned replies, no other thread). Each tree is measured with its
own bench scripts (their APIs differ across commits; the quantity is the same: one step on the paper-sim
setup as the daemon builds it, one HOLD cycle on configs/platform.yaml). Prints every run, the medians
and the ratio this tree / the other. A benchmark figure, not a test.

    python bench/bench_against.py /work/wt/old41 [--rounds 3] [--cycles 5000]

Issue 25 item 4: within 1.2x of 41eb75a for both.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def worker(tree: Path, cycles: int) -> dict[str, float]:
    """In the subprocess: import the tree's own bench modules and measure."""
    sys.path.insert(0, str(tree / "bench"))
    import bench_controller  # the tree's own, by sys.path
    import bench_loop
    from ndoarm.offline import load_setup

    step_med, step_p99 = bench_controller.bench("ndo-bgftsmc", load_setup("paper-sim"))
    cyc = bench_loop.isolated(cycles)
    return {
        "step_med": step_med,
        "step_p99": step_p99,
        "cycle_med": cyc["comp_med"],
        "cycle_p99": cyc["comp_p99"],
        "faults": cyc["faults"],
    }


def run(tree: Path, cycles: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    out = subprocess.run(
        [sys.executable, __file__, "--worker", str(tree), "--cycles", str(cycles)],
        cwd=tree,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def loadavg() -> str:
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", nargs="?", type=Path, help="the tree to compare against (a worktree)")
    ap.add_argument("--new", type=Path, default=HERE, help="this tree (default: the bench's own)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cycles", type=int, default=5000)
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker is not None:
        print(json.dumps(worker(a.worker.resolve(), a.cycles)))
        return 0
    if a.other is None:
        ap.error("name the tree to compare against")
    trees = {"old": a.other.resolve(), "new": a.new.resolve()}
    print(f"old: {trees['old']}\nnew: {trees['new']}\nPython {sys.version.split()[0]}, {a.rounds} rounds")
    cols = f"{'step med':>9} {'step p99':>9} {'cycle med':>10} {'cycle p99':>10}"
    print(f"{'round':>5} {'tree':>4} {cols}  load")
    runs: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
    for k in range(a.rounds):
        order = ("old", "new") if k % 2 == 0 else ("new", "old")  # alternate which goes first, too
        for name in order:
            r = run(trees[name], a.cycles)
            runs[name].append(r)
            print(
                f"{k + 1:>5} {name:>4} {r['step_med']:>9.2f} {r['step_p99']:>9.2f} "
                f"{r['cycle_med']:>10.2f} {r['cycle_p99']:>10.2f}  {loadavg()}"
                + (f"  faults {r['faults']}" if r["faults"] else "")
            )
    qs = ("step_med", "cycle_med")
    med = {n: {q: statistics.median(r[q] for r in rs) for q in qs} for n, rs in runs.items()}
    print("medians of the runs' medians (us):")
    for q, label in (("step_med", "NDO-BGFTSMC step"), ("cycle_med", "canned cycle")):
        ratio = med["new"][q] / med["old"][q]
        print(f"  {label:<17} old {med['old'][q]:7.2f}  new {med['new'][q]:7.2f}  new/old {ratio:5.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
