"""Cost of one cycle's feedback bookkeeping (daemon/feedback.py): three replies taken and the cycle's read
closed, with its checks (ages, freshness, consecutive replies, and the motion window's integral check).
Two kinds of replies: a joint at rest, and joints moving (a sine, so every check does its arithmetic).
Prints median and p99 in microseconds per cycle, in batches of 1000 cycles; figures, not pass/fail."""

from __future__ import annotations

import gc
import math
import statistics
import sys
import time

from ndoarm.daemon.feedback import JointFeedback
from ndoarm.daemon.safety_config import SafetyConfig
from ndoarm.motor import JointReply

CFG = SafetyConfig(torque_limit=(18.0, 18.0, 7.0), position_limits=((-3.0, 3.0),) * 3)
BATCH = 1000


def replies(moving: bool, n: int) -> list[list[JointReply]]:
    out = []
    for k in range(n):
        t = k * 1e-3
        q = 0.5 * math.sin(2.0 * t) if moving else 0.0
        v = math.cos(2.0 * t) if moving else 0.0
        out.append([JointReply(i, q, v, 0.0, 30.0, 0, True, q) for i in range(3)])
    return out


def run(moving: bool, batches: int) -> list[float]:
    fb = JointFeedback(CFG, 1e-3)
    reps = replies(moving, batches * BATCH)
    per_cycle = []
    gc.disable()
    try:
        for b in range(batches):
            t0 = time.perf_counter()
            for k in range(b * BATCH, (b + 1) * BATCH):
                fb.commanded(k - 0.5, k - 1)
                for r in reps[k]:
                    fb.on_reply(r, k, k)
                fb.end_read(k, False)
            per_cycle.append((time.perf_counter() - t0) / BATCH * 1e6)
    finally:
        gc.enable()
    assert fb.counters.inconsistent == 0, fb.inconsistency
    return per_cycle


def main() -> int:
    batches = int(sys.argv[1]) if len(sys.argv) > 1 else 100
    print(f"feedback read + checks, 3 joints, {batches} x {BATCH} cycles (us per cycle)")
    for name, moving in (("at rest", False), ("moving", True)):
        x = sorted(run(moving, batches))
        p99 = x[min(len(x) - 1, int(0.99 * len(x)))]
        print(f"{name:<8} median {statistics.median(x):6.2f}  p99 {p99:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
