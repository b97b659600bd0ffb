"""`ndod --config sim --pacing clock`, enable, start paper, S seconds, N tries (issue 10, item 8): the
embedded arm in real time, which is what a user runs to see it work. Prints per try whether it faulted,
the deadlines run, ndod's own compute and the embedded arm's time per cycle (issue 25 item 2: reported
apart; a tree from before that has no "arm" figure and counts the arm in compute), and the machine's load
average before and after each try (the machine is shared). Usage: bench_clock_sim.py [TRIES [SECONDS]]
(default 10 x 60).
"""

from __future__ import annotations

import os
import sys
import time

from ndod_proc import ctl, ndod


def one(seconds: float) -> dict:
    with ndod(f"trajectories: {{paper_duration_s: {seconds}}}\n", "--pacing", "clock") as (sock, _):
        ok = ctl(sock, "enable").get("ok") and ctl(sock, "start", "paper").get("ok")
        t_end = time.monotonic() + seconds + 5
        st: dict = {}
        while time.monotonic() < t_end:
            st = ctl(sock, "status").get("result", {})
            if st.get("state") != "RUNNING":
                break
            time.sleep(0.5)
        s = ctl(sock, "stats").get("result", {})
        run, skipped = s.get("cycles", 0), s.get("skipped_cycles", 0)
        return {
            "started": bool(ok),
            "state": st.get("state"),
            "fault": st.get("fault", ""),
            "deadlines_run_pct": 100.0 * run / max(1, run + skipped),
            "compute_median_us": s.get("compute", {}).get("median_us"),
            "arm_median_us": s.get("arm", {}).get("median_us"),
            "stale_cycles": s.get("feedback", {}).get("stale_cycles"),
        }


def _us(x: float | None) -> str:
    return "-" if x is None else f"{x:.0f} us"


def main() -> int:
    tries = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 60.0
    print(f"ndod --config sim --pacing clock: enable, start paper ({seconds:g} s), {tries} tries")
    faults = 0
    for i in range(tries):
        load0 = os.getloadavg()[0]
        r = one(seconds)
        load1 = os.getloadavg()[0]
        bad = not r["started"] or r["state"] != "HOLD" or bool(r["fault"])
        faults += bad
        print(
            f"try {i + 1:2d}: {'FAULT ' + r['fault'] if bad else 'ok, ended in HOLD'}"
            f"   deadlines run {r['deadlines_run_pct']:.2f} %"
            f"   ndod compute median {_us(r['compute_median_us'])}"
            f"   sim arm median {_us(r['arm_median_us'])}   stale cycles {r['stale_cycles']}"
            f"   load {load0:.2f} -> {load1:.2f}"
        )
    print(f"{tries - faults} of {tries} tries without a fault")
    return 0


if __name__ == "__main__":
    sys.exit(main())
