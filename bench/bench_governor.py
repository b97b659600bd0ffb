"""The motion envelope's cost per cycle (trajectory/envelope.py ``Governor.step``, 3 joints), in the three
ways a cycle can go: every joint's proposal passed unchanged (the usual cycle: a validated plan far from
the limits), shaped (a proposal that jerks beyond the limit), and braking at a limit. Prints the median
and p99 over repeated blocks; figures, not pass/fail (this machine's noise included).

    .venv/bin/python bench/bench_governor.py
"""

from __future__ import annotations

import math
import time

import numpy as np

from ndoarm.control.controllers import RefSample
from ndoarm.trajectory.envelope import Envelope
from ndoarm.trajectory.governor import Governor

T = 1e-3
ENV = Envelope.from_limits([(-3.0, 3.0)] * 3, [10.0] * 3, [50.0] * 3, [5000.0] * 3, 0.02, T)
BOUNDED = (True, True, True)


def _sine(k: int) -> RefSample:
    x = k * T
    s, c = math.sin(x), math.cos(x)
    return RefSample((s, s, s), (c, c, c), (-s, -s, -s))


def _case(name: str, make, reset, n: int = 2000, blocks: int = 30) -> None:
    per: list[float] = []
    for _ in range(blocks):
        g = Governor(ENV)
        g.reset(reset)
        first = make(0)  # the governor's state at the source's own first sample (as after its approach)
        g.p, g.v, g.a = list(first.q), list(first.qd), list(first.qdd)
        props = [make(k) for k in range(1, n + 1)]
        t0 = time.perf_counter()
        for p in props:
            g.step(p, BOUNDED)
        per.append((time.perf_counter() - t0) / n * 1e6)
    a = np.array(per)
    print(
        f"{name:<34} median {np.median(a):6.2f} us/cycle  p99 {np.percentile(a, 99):6.2f}"
        f"  (passed/shaped/braked cycles in the last block: {n - g.shaped - g.braked}/{g.shaped}/{g.braked})"
    )


def main() -> None:
    print("Governor.step, 3 joints, 1 kHz envelope (10 rad/s, 50 rad/s^2, 5000 rad/s^3, margin 0.02 rad)")
    _case("pass-through (the paper's sine)", _sine, (0.0, 0.0, 0.0))
    _case(
        "shaped (a 0.1 rad step every 50 ms)",
        lambda k: RefSample((0.1 * (k // 50 % 2),) * 3, (0.0,) * 3, (0.0,) * 3),
        (0.0,) * 3,
    )
    _case(
        "braking (coasting at 2 rad/s to +3)",
        lambda k: RefSample((2.0 + 2.0 * k * T,) * 3, (2.0,) * 3, (0.0,) * 3),
        (2.0,) * 3,
    )


if __name__ == "__main__":
    main()
