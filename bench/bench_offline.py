"""Speed of the offline simulator: the 10 s paper scenario in `sampled` mode (1 kHz controller, plant
RK4 at 10 kHz) and in `continuous` mode, per controller, as a multiple of real time. A figure, not a test.

Target (issue 2): sampled >= 20x real time.
"""

from __future__ import annotations

import sys

from ndoarm.offline import load_setup, simulate


def main() -> int:
    names = sys.argv[1:] or ["ndo-bgftsmc", "bgftsmc"]
    print(f"{'mode':<11} {'controller':<13} {'wall s':>7} {'x real time':>12}")
    for mode in ("sampled", "continuous"):
        setup = load_setup("paper-sim", mode)
        for name in names:
            tr = simulate(setup, name, mode)
            print(f"{mode:<11} {name:<13} {tr.wall_s:>7.2f} {setup.scenario.duration / tr.wall_s:>11.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
