"""Per-step cost of every controller's ``step`` (the daemon's 1 kHz call), including M, C, G and the
observer. Prints median and p99 in microseconds. A benchmark figure, not a test.

Target (issue 2): NDO-BGFTSMC <= 10 us median on the development machines.
"""

from __future__ import annotations

import gc
import math
import statistics
import sys
import time

from ndoarm.control.controllers import CONTROLLERS, ArmState
from ndoarm.offline import load_setup
from ndoarm.trajectory import Sinusoid

N = 20000


def bench(name: str, setup) -> tuple[float, float]:
    from ndoarm.control import make_controller
    from ndoarm.offline.simulate import reply_lsb

    # as the daemon builds it: the replies' quantization cells on (docs/controller.md 8h)
    ctrl = make_controller(setup.controller, setup.arm, name, reply_lsb=reply_lsb(setup))
    traj = Sinusoid()
    refs = [traj.at(i * 1e-3) for i in range(N)]
    states = [
        ArmState(
            (r.q[0] + 1e-3 * math.sin(i), r.q[1] - 2e-3, r.q[2] + 1e-3),
            (r.qd[0] + 0.01, r.qd[1], r.qd[2] - 0.01),
        )
        for i, r in enumerate(refs)
    ]
    ctrl.reset(states[0])
    step = ctrl.step
    clock = time.perf_counter_ns
    samples = [0] * N
    gc.collect()
    gc.disable()
    try:
        for i in range(N):
            t0 = clock()
            step(states[i], refs[i])
            samples[i] = clock() - t0
    finally:
        gc.enable()
    samples.sort()
    return statistics.median(samples) / 1e3, samples[int(0.99 * N)] / 1e3


def main() -> int:
    setup = load_setup(sys.argv[1] if len(sys.argv) > 1 else "paper-sim")
    print(f"controller step cost, {N} steps, config {setup.name}, Python {sys.version.split()[0]}")
    print(f"{'controller':<14} {'median us':>10} {'p99 us':>10}")
    for name in CONTROLLERS:
        med, p99 = bench(name, setup)
        print(f"{name:<14} {med:>10.2f} {p99:>10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
