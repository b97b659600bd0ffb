"""The paper's comparison: each controller simulated (in parallel processes), as configured and at a
common torque budget (offline/budget.py); metrics.json, table.md and the figures written."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.control.controllers import CONTROLLERS, PAPER_COMPARISON
from ndoarm.control.model import Vec3
from ndoarm.offline.budget import actuator_peak, common_budget, flags, over, with_budget
from ndoarm.offline.metrics import metrics
from ndoarm.offline.response import summary
from ndoarm.offline.scenario import load_setup
from ndoarm.offline.simulate import simulate, torque_lsb
from ndoarm.offline.trace import Trace

Runs = dict[str, Trace]  # variant ("run", "clean_step", "hold") -> its trace


NOTES = {  # what the torque figures of metrics.json measure
    "peak_torque": "N m per joint: max |tau| over the whole run, the start-up transient included",
    "actuator_peak": "N m per joint: the scenario's motors' peak torque through the gear",
    "actuator_clamp": "whether the scenario clamps the torque at actuator_peak (false: the motors only"
    " set the replies' resolution, so a law may command more than they have)",
    "over_actuator": "per joint: peak_torque above actuator_peak",
    "peak_over_budget": "per joint: peak_torque / the budget's torque (a ratio; <= 1 within it)",
    "torque_budgets": "every law again with its torque clamped at a common budget: the motors' peak"
    " where the scenario clamps at its motors, else NDO-BGFTSMC's own peak per joint as configured;"
    " 'clamped' lists the runs simulated again (a run within the budget is the same run)",
}


def _variants(setup: Any, controller: str) -> tuple[str, ...]:
    """The runs of one controller: the scenario, the clean step (when the scenario has one, for the
    observer's controllers) and the static hold (docs/controller.md 5.5)."""
    obs = CONTROLLERS[controller].with_observer
    return ("run", "clean_step", "hold") if obs and any(setup.scenario.clean_step_torque) else ("run", "hold")


def _run_one(args: tuple[str, str, str, bool, tuple[str, ...], Vec3 | None]) -> tuple[str, Runs]:
    """One controller's runs (``variants``), with its torque clamped at ``budget`` when one is given."""
    setup_name, controller, mode, with_step, variants, budget = args
    setup = load_setup(setup_name, mode)
    if budget is not None:
        setup = with_budget(setup, budget)
    return controller, {
        v: simulate(setup, controller, mode, with_step and v == "run", variant=v) for v in variants
    }


def _run_all(
    args: Sequence[tuple[str, str, str, bool, tuple[str, ...], Vec3 | None]],
    jobs: int,
    progress: Callable[[str], None] | None,
    what: str,
) -> dict[str, Runs]:
    out: dict[str, Runs] = {}

    def done(i: int, name: str, runs: Runs) -> None:
        out[name] = runs
        if progress:
            progress(
                f"[{i}/{len(args)}] {name} ({what}) done in {sum(r.wall_s for r in runs.values()):.1f} s"
            )

    if jobs == 1 or len(args) <= 1:
        for i, a in enumerate(args, 1):
            done(i, *_run_one(a))
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, len(args))) as ex:
            futs = [ex.submit(_run_one, a) for a in args]
            for i, f in enumerate(as_completed(futs), 1):
                done(i, *f.result())
    return out


def controller_metrics(setup: Any, tr: Trace, step: Trace | None, hold: Trace | None) -> dict[str, Any]:
    sc = setup.scenario
    step_spec = (sc.clean_step_time, sc.clean_step_torque)
    return {**metrics(tr), **summary(tr, step, hold, step_spec, torque_lsb(setup))}


def _peak(tr: Trace) -> list[float]:
    return [float(x) for x in np.abs(tr.tau).max(axis=0)]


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
    """Simulate each controller as configured and again at the common torque budget (offline/budget.py),
    write DIR/metrics.json, DIR/table.md and figures (of the as-configured runs); return the metrics."""
    setup = load_setup(scenario, mode)  # validate once, in this process, before forking
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(controllers)))
    t0 = time.perf_counter()
    args = [(scenario, c, mode, with_step, _variants(setup, c), None) for c in controllers]
    runs = _run_all(args, jobs, progress, mode)
    ctl = {c: controller_metrics(setup, *_ordered(runs[c])) for c in controllers}
    budget = common_budget(setup, {c: ctl[c]["peak_torque"] for c in controllers})
    # at the budget: a run whose peak is within it is the same run (the clamp never acts), so only the
    # runs over it are simulated again
    again = {
        c: tuple(v for v, tr in runs[c].items() if any(over(_peak(tr), budget.torque))) for c in controllers
    }
    redo = [(scenario, c, mode, with_step, vs, budget.torque) for c, vs in again.items() if vs]
    clamped = _run_all(redo, jobs, progress, f"{mode}, at the budget")
    at = {c: {**runs[c], **clamped.get(c, {})} for c in controllers}
    bctl = {c: controller_metrics(setup, *_ordered(at[c])) for c in controllers}
    actuator = actuator_peak(setup)
    for m in (*ctl.values(), *bctl.values()):
        m.update(flags(m["peak_torque"], budget.torque, actuator))
    result: dict[str, Any] = {
        "scenario": setup.name,
        "mode": mode,
        "disturbance_step": with_step,
        "actuator_peak": list(actuator),
        "actuator_clamp": setup.scenario.use_motor_torque_limits,
        "controllers": ctl,
        "torque_budgets": {
            budget.name: {
                "basis": budget.basis,
                "torque": list(budget.torque),
                "clamped": {c: list(vs) for c, vs in again.items() if vs},
                "controllers": bctl,
            }
        },
        "wall_s": time.perf_counter() - t0,
        "notes": NOTES,
    }
    (out / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "table.md").write_text(format_table(result))
    if figures:
        from ndoarm.offline.figures import comparison_figures

        comparison_figures({c: runs[c]["run"] for c in controllers}, out)
    return result


def _ordered(runs: Runs) -> tuple[Trace, Trace | None, Trace | None]:
    return runs["run"], runs.get("clean_step"), runs.get("hold")


def format_table(result: dict[str, Any]) -> str:
    """The comparison as configured, then at each common torque budget (offline/budget.py): for each,
    the paper's Table 3 layout (MSE per joint per controller), the percentage by which NDO-BGFTSMC
    lowers each other controller's MSE, the supporting metrics with each run's peak torque against the
    budget and the actuator, and the metrics under real feedback."""
    act = result.get("actuator_peak")
    budgets = result.get("torque_budgets") or {}
    budget = next(iter(budgets.values()))["torque"] if budgets else None
    lines = [
        f"# {result['scenario']} / {result['mode']}"
        + (" / with explicit disturbance step" if result.get("disturbance_step") else ""),
    ]
    if budgets:
        lim = "the motors' peak torque" if result.get("actuator_clamp") else "no actuator clamp"
        lines += ["", f"## As configured ({lim})"]
    lines += comparison_tables(result["controllers"], budget, act)
    for b in budgets.values():
        clamped = b["clamped"]
        which = (
            "; ".join(f"{c} ({', '.join(vs)})" for c, vs in clamped.items())
            if clamped
            else "none: every run above is within it"
        )
        lines += [
            "",
            f"## At a common torque budget of {_vec(b['torque'], '.1f')} N m",
            "",
            f"Every law saturated at {b['basis']}. Runs over the budget, run again clamped at it: {which}; "
            "the others are the runs above.",
        ]
        lines += comparison_tables(b["controllers"], b["torque"], act)
    if act is not None:
        clamp = (
            "the scenario clamps every command at it"
            if result.get("actuator_clamp")
            else "the scenario does not clamp at it (use_motor_torque_limits: false), so a flagged run "
            "asks for torque those motors cannot give"
        )
        lines += [
            "",
            f"peak > actuator: the joints whose peak |tau| exceeds their motor's peak torque "
            f"({_vec(act, '.1f')} N m, motor table); {clamp}.",
        ]
    return "\n".join(lines) + "\n"


def _vec(v: list[float], f: str) -> str:
    return " / ".join(format(x, f) for x in v)


def comparison_tables(
    ctl: dict[str, Any], budget: list[float] | None, actuator: list[float] | None
) -> list[str]:
    """One comparison's tables (see format_table)."""
    lines = [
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
    extra_head = extra_rule = ""
    if budget is not None:
        extra_head += " peak / budget |"
        extra_rule += "---|"
    if actuator is not None:
        extra_head += " peak > actuator |"
        extra_rule += "---|"
    lines += [
        "",
        "| controller | max abs e after 1 s (rad) | peak torque (N m) | torque TV after 0.245 s (N m/s) "
        "| NDO 5 % settling (s) | NDO overshoot (%) | stable |" + extra_head,
        "|---|---|---|---|---|---|---|" + extra_rule,
    ]

    def fmt(v: list[float | None] | None, f: str) -> str:
        if v is None:
            return "-"
        return " / ".join("-" if x is None else format(x, f) for x in v)

    for name, m in ctl.items():
        row = (
            f"| {name} | {fmt(m['max_abs_error_after_1s'], '.1e')} | {fmt(m['peak_torque'], '.1f')} "
            f"| {fmt(m['torque_tv'], '.0f')} | {fmt(m['ndo_settling_s'], '.3f')} "
            f"| {fmt(m['ndo_overshoot_pct'], '.1f')} | {'yes' if m['stable'] else 'NO'} |"
        )
        if budget is not None:
            row += f" {fmt(m.get('peak_over_budget'), '.2f')} |"
        if actuator is not None:
            hit = [f"j{j + 1}" for j, o in enumerate(m.get("over_actuator") or ()) if o]
            row += f" {'yes: ' + ', '.join(hit) if hit else 'no'} |"
        lines.append(row)
    return lines + response_table(ctl)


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
