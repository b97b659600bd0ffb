"""HIL experiment (`make hil-full`, not the gate): the paper's platform experiment redone over the bus
(docs/controller.md 5.5). NDO-BGFTSMC and NDO-LSMC track the whole paper trajectory on the platform arm
(ndo-simarm, lockstep, vcan0), recorded by ndoctl and judged by the offline simulator's metrics and by the
arm's ground truth; then a contact injected late in the NDO-BGFTSMC run ends it in a contact FAULT.

In an emulated guest one run of the paper trajectory is five minutes or more, so the two runs are made
once (the ``experiment`` fixture) and the table is written to out/hil-full/results.md for
docs/results/. Run it whenever the controller, the plant, the codec or the loop changes."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

from .conftest import ACCEL, ROOT, Hil
from .platform_runs import Plan, run

pytestmark = pytest.mark.full

CONTACT_AT = 9.4  # s of the trajectory: qd_d = cos 9.4 = -1.0 rad/s, mid-motion
JUDGED = (0.0, 9.3)  # the metrics' window, before the contact
LAWS = ("ndo-bgftsmc", "ndo-lsmc")


def _print(*a: object) -> None:
    print(*a, flush=True)


@pytest.fixture(scope="module")
def experiment(tmp_path_factory) -> dict:
    hil = Hil(tmp_path_factory.mktemp("experiment"))
    try:
        return {c: run(hil, c, Plan(10.0, JUDGED, CONTACT_AT if c == "ndo-bgftsmc" else None)) for c in LAWS}
    finally:
        hil.close()


def _machine() -> str:
    node = os.uname().nodename
    return "the qemu guest of tools/vcan-guest.sh" if node in ("", "(none)") else node


def _commit() -> str:
    sha = os.environ.get("NDOARM_COMMIT")
    if sha:
        return sha
    argv = ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"]
    r = subprocess.run(argv, capture_output=True, text=True)
    return r.stdout.strip() or "unknown"


def _table(got: dict) -> list[str]:
    f = lambda v, fmt: " / ".join("-" if x is None else format(x, fmt) for x in v)  # noqa: E731
    rows = [
        "| controller | MSE after 1 s, replies (rad^2) | MSE after 1 s, true angle (rad^2) "
        "| reversal response (ms) | glitch (mrad) | torque TV (N m/s) |",
        "|---|---|---|---|---|---|",
    ]
    for c, m in got.items():
        rows.append(
            f"| {c} | {f(m['mse_after_1s'], '.2e')} | {f(m['truth_mse'], '.2e')} "
            f"| {f(m['response_ms'], '.0f')} | {f(m['glitch_mrad'], '.2f')} | {f(m['torque_tv'], '.1f')} |"
        )
    return rows


def test_the_platform_experiment_over_the_bus(experiment):
    got = experiment
    b, lsmc = got["ndo-bgftsmc"], got["ndo-lsmc"]
    red = [(o - r) / o * 100 for r, o in zip(b["truth_mse"], lsmc["truth_mse"], strict=True)]
    lines = [
        f"# HIL experiment: the platform arm over vcan0 ({time.strftime('%Y-%m-%d')}, commit {_commit()})",
        "",
        f"Machine: {_machine()}, {os.cpu_count()} CPUs, guest accel {ACCEL}.",
        "Command: `make hil-full` (tests/hil/test_hil_experiment.py). ndod in `replies` pacing,",
        "ndo-simarm in lockstep: the figures do not depend on the emulation's speed. Window: [1, 9.3] s",
        "of the 10 s paper trajectory. The replies' MSE includes their rounding (LSB^2/12 = 1.21e-8 "
        "rad^2 a joint); the true angle's does not.",
        "",
        *_table(got),
        "",
        f"By the arm's true angles NDO-BGFTSMC lowers NDO-LSMC's MSE after 1 s by"
        f" {' / '.join(f'{x:.0f}' for x in red)} % (the paper: 55 %).",
        f"Contact at {CONTACT_AT} s of the trajectory: `{b['fault']}`,"
        f" {b['cycles']} cycles after the arm took it.",
    ]
    out = Path(os.environ.get("NDOARM_HIL_OUT") or ROOT / "out" / "hil-full")  # tools/hil.sh: shared
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text("\n".join(lines) + "\n")
    _print("\n".join(lines))
    assert all(m["max_e"] < 0.01 for m in got.values()), got
    assert all(r < o for r, o in zip(b["truth_mse"], lsmc["truth_mse"], strict=True)), got
    assert all(r < o for r, o in zip(b["mse_after_1s"], lsmc["mse_after_1s"], strict=True)), got
    assert all(x <= 1e-7 for x in b["mse_after_1s"]), b
    assert b["fault"].startswith("contact: joint 1 (shoulder)"), b["fault"]
    assert b["fault_t"] >= b["t_inject"], b  # no false contact before it
    assert b["cycles"] <= 20, b
    assert lsmc["faults"] == 0 and lsmc["rejected"] == 0 and lsmc["tracked_s"] >= 10.0 - 2e-3, lsmc
