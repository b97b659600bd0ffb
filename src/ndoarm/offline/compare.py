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
from ndoarm.offline.response import summary
from ndoarm.offline.scenario import load_setup
from ndoarm.offline.simulate import simulate, torque_lsb
from ndoarm.offline.trace import Trace


def _run_one(args: tuple[str, str, str, bool]) -> tuple[str, Trace, Trace | None, Trace | None]:
    """One controller: the scenario run, and (when the scenario has a clean step / for the observer's
    controllers, and always for the hold) the clean-step and static-hold runs (docs/controller.md 5.5)."""
    setup_name, controller, mode, with_step = args
    setup = load_setup(setup_name, mode)
    tr = simulate(setup, controller, mode, with_step)
    step = None
    if tr.has_observer and any(setup.scenario.clean_step_torque):
        step = simulate(setup, controller, mode, variant="clean_step")
    hold = simulate(setup, controller, mode, variant="hold")
    return controller, tr, step, hold


def controller_metrics(setup: Any, tr: Trace, step: Trace | None, hold: Trace | None) -> dict[str, Any]:
    sc = setup.scenario
    step_spec = (sc.clean_step_time, sc.clean_step_torque)
    return {**metrics(tr), **summary(tr, step, hold, step_spec, torque_lsb(setup))}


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
    extra: dict[str, tuple[Trace | None, Trace | None]] = {}
    args = [(scenario, c, mode, with_step) for c in controllers]
    t0 = time.perf_counter()
    if jobs == 1:
        for i, a in enumerate(args, 1):
            name, tr, step, hold = _run_one(a)
            traces[name] = tr
            extra[name] = (step, hold)
            if progress:
                progress(f"[{i}/{len(args)}] {name} ({mode}) done in {tr.wall_s:.1f} s")
    else:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = [ex.submit(_run_one, a) for a in args]
            for i, f in enumerate(as_completed(futs), 1):
                name, tr, step, hold = f.result()
                traces[name] = tr
                extra[name] = (step, hold)
                if progress:
                    progress(f"[{i}/{len(args)}] {name} ({mode}) done in {tr.wall_s:.1f} s")
    result: dict[str, Any] = {
        "scenario": setup.name,
        "mode": mode,
        "disturbance_step": with_step,
        "controllers": {c: controller_metrics(setup, traces[c], *extra[c]) for c in controllers},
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
    return "\n".join(lines + response_table(ctl)) + "\n"


def response_table(ctl: dict[str, Any]) -> list[str]:
    """The metrics under real feedback (docs/controller.md 5.5), per joint j1 / j2 / j3."""

    def f(v: list[Any] | None, fmt: str) -> str:
        if v is None:
            return "-"
        return " / ".join("-" if x is None or x != x else format(x, fmt) for x in v)

    def sub(v: list[dict[str, float]] | None, key: str, fmt: str) -> str:
        return "-" if v is None else f([d[key] for d in v], fmt)

    lines = [
        "",
        "Under real feedback (docs/controller.md 5.5), per joint:",
        "",
        "| controller | MSE after 1 s (rad^2) | D_hat noise (N m rms) | clean step settling (s) "
        "| clean step overshoot (%) | reversal response (ms) | reversal glitch (mrad) "
        "| hold sign changes (1/s) | hold peak-to-peak (N m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, m in ctl.items():
        cs, hc = m.get("clean_step"), m.get("hold_chatter")
        lines.append(
            f"| {name} | {f(m['mse_after_1s'], '.1e')} | {f(m['dhat_noise_rms'], '.3f')} "
            f"| {sub(cs, 'settling_s', '.3f')} | {sub(cs, 'overshoot_pct', '.1f')} "
            f"| {f(m['reversal_response_ms'], '.0f')} | {f(m['reversal_glitch_mrad'], '.2f')} "
            f"| {sub(hc, 'sign_changes_per_s', '.0f')} | {sub(hc, 'peak_to_peak', '.3f')} |"
        )
    return lines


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
