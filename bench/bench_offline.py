"""Speed of the offline simulator: the 10 s paper scenario in `sampled` mode (1 kHz controller, plant RK4
at the scenario's rate, 2 kHz, beside the former 10 kHz) and in `continuous` mode (2 x 1e-4 s steps away
from discontinuities, beside the fixed 1e-4 s reference), per controller, as a multiple of real time, in
one run. A figure, not a test (tests/test_offline.py checks the accuracy).

Targets (issue 15): sampled >= 20x real time; continuous >= 3x.
"""

from __future__ import annotations

import sys
from dataclasses import replace

from ndoarm.offline import load_setup, simulate


def main() -> int:
    names = sys.argv[1:] or ["ndo-bgftsmc", "bgftsmc"]
    print(f"{'mode':<11} {'plant':<10} {'controller':<13} {'wall s':>7} {'x real time':>12}")
    for mode in ("sampled", "continuous"):
        setup = load_setup("paper-sim", mode)
        ref = replace(setup, scenario=replace(setup.scenario, continuous_coarsen=1))
        variants = [("2x1e-4 s", setup), ("1e-4 s", ref)]
        if mode == "sampled":
            former = replace(setup, scenario=replace(setup.scenario, plant_rate_hz=10000.0))
            variants = [(f"{setup.scenario.plant_rate_hz / 1e3:g} kHz", setup), ("10 kHz", former)]
        for label, s in variants:
            for name in names:
                tr = simulate(s, name, mode)
                x = s.scenario.duration / tr.wall_s
                print(f"{mode:<11} {label:<10} {name:<13} {tr.wall_s:>7.2f} {x:>11.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
