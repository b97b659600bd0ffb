"""The paper's comparison: each controller simulated (in parallel processes), metrics.json, table.md and
the figures written."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from ndoarm.control.controllers import PAPER_COMPARISON
from ndoarm.offline.metrics import metrics
from ndoarm.offline.scenario import load_setup
from ndoarm.offline.simulate import simulate
from ndoarm.offline.trace import Trace


def _run_one(args: tuple[str, str, str, bool]) -> tuple[str, Trace]:
    setup_name, controller, mode, with_step = args
    return controller, simulate(load_setup(setup_name, mode), controller, mode, with_step)


def run_comparison(
    scenario: str,
    controllers: Sequence[str],
    mode: str,
    out_dir: str | Path,
    *,
    with_step: bool = False,
    jobs: int | None = None,
    figures: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Simulate each controller, write DIR/metrics.json, DIR/table.md and figures; return the metrics."""
    setup = load_setup(scenario, mode)  # validate once, in this process, before forking
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(controllers)))
    traces: dict[str, Trace] = {}
    args = [(scenario, c, mode, with_step) for c in controllers]
    t0 = time.perf_counter()
    if jobs == 1:
        for i, a in enumerate(args, 1):
            name, tr = _run_one(a)
            traces[name] = tr
            if progress:
                progress(f"[{i}/{len(args)}] {name} ({mode}) done in {tr.wall_s:.1f} s")
    else:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = [ex.submit(_run_one, a) for a in args]
            for i, f in enumerate(as_completed(futs), 1):
                name, tr = f.result()
                traces[name] = tr
                if progress:
                    progress(f"[{i}/{len(args)}] {name} ({mode}) done in {tr.wall_s:.1f} s")
    result: dict[str, Any] = {
        "scenario": setup.name,
        "mode": mode,
        "disturbance_step": with_step,
        "controllers": {c: metrics(traces[c]) for c in controllers},
        "wall_s": time.perf_counter() - t0,
    }
    (out / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "table.md").write_text(format_table(result))
    if figures:
        from ndoarm.offline.figures import comparison_figures

        comparison_figures({c: traces[c] for c in controllers}, out)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The paper's Table 3 layout (MSE per joint per controller), the percentage by which NDO-BGFTSMC
    lowers each other controller's MSE, and the supporting metrics."""
    ctl = result["controllers"]
    lines = [
        f"# {result['scenario']} / {result['mode']}"
        + (" / with explicit disturbance step" if result.get("disturbance_step") else ""),
        "",
        "| controller | MSE joint 1 (rad^2) | MSE joint 2 (rad^2) | MSE joint 3 (rad^2) |",
        "|---|---|---|---|",
    ]
    for name, m in ctl.items():
        lines.append(f"| {name} | " + " | ".join(f"{v:.3e}" for v in m["mse"]) + " |")
    ref = ctl.get("ndo-bgftsmc")
    if ref is not None and len(ctl) > 1:
        lines += [
            "",
            "MSE reduction of NDO-BGFTSMC against each controller, (MSE_other - MSE_ndo) / MSE_other:",
            "",
            "| against | joint 1 | joint 2 | joint 3 |",
            "|---|---|---|---|",
        ]
        for name, m in ctl.items():
            if name == "ndo-bgftsmc":
                continue
            red = [
                (o - r) / o * 100.0 if o > 0 else float("nan")
                for o, r in zip(m["mse"], ref["mse"], strict=True)
            ]
            lines.append(f"| {name} | " + " | ".join(f"{v:.1f} %" for v in red) + " |")
    lines += [
        "",
        "| controller | max abs e after 1 s (rad) | peak torque (N m) | torque TV after 0.245 s (N m/s) "
        "| NDO 5 % settling (s) | NDO overshoot (%) | stable |",
        "|---|---|---|---|---|---|---|",
    ]

    def fmt(v: list[float | None] | None, f: str) -> str:
        if v is None:
            return "-"
        return " / ".join("-" if x is None else format(x, f) for x in v)

    for name, m in ctl.items():
        lines.append(
            f"| {name} | {fmt(m['max_abs_error_after_1s'], '.1e')} | {fmt(m['peak_torque'], '.1f')} "
            f"| {fmt(m['torque_tv'], '.0f')} | {fmt(m['ndo_settling_s'], '.3f')} "
            f"| {fmt(m['ndo_overshoot_pct'], '.1f')} | {'yes' if m['stable'] else 'NO'} |"
        )
    return "\n".join(lines) + "\n"


def default_controllers(spec: str) -> list[str]:
    from ndoarm.control.controllers import CONTROLLERS

    if spec == "all":
        return [*PAPER_COMPARISON, "ctpd"]
    if spec == "paper":
        return list(PAPER_COMPARISON)
    names = [s.strip() for s in spec.split(",") if s.strip()]
    for n in names:
        if n not in CONTROLLERS:
            raise ValueError(
                f"unknown controller {n!r}; expected all, paper or some of {', '.join(CONTROLLERS)}"
            )
    return names


def stderr_progress(msg: str) -> None:
    if sys.stderr.isatty():
        sys.stderr.write(msg + "\n")
        sys.stderr.flush()
