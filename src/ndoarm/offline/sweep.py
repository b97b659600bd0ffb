"""Robustness sweeps (issue 15, docs/controller.md 5.7): every controller of the comparison over a grid
of model error (hbar: M0 = hbar M), payload (on the plant, not the model), friction mis-identification
(the plant's friction scaled, the feed-forward as identified) and feedback quantization on / off, in
sampled mode, run through any ``concurrent.futures.Executor``: local processes by default, or a cluster
engine's executor (Dask distributed's ``Client.get_executor()``, ``--executor dask:ADDRESS``)."""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from ndoarm.offline.imperfections import Imperfection, apply, imperfections
from ndoarm.offline.metrics import metrics
from ndoarm.offline.response import dhat_noise_rms, mse_after
from ndoarm.offline.scenario import load_setup
from ndoarm.offline.simulate import simulate

GRID: dict[str, tuple[Any, ...]] = {  # CHOSEN: the issue's ranges, 3-5 points each
    "hbar": (0.8, 0.9, 1.0, 1.1, 1.2),
    "payload_kg": (0.0, 0.25, 0.5),  # the platform only (the paper arm's links weigh 1-2 kg)
    "friction": (0.7, 1.0, 1.3),  # the plant's friction / the identified one
    "quantize": (True, False),
    "imperfection": ("nominal",),  # or kinds of offline/imperfections.py, each at the worst of its range
}
METRICS = ("mse_after_1s", "max_abs_error_after_1s", "torque_tv", "dhat_noise_rms")


@dataclass(frozen=True, slots=True)
class Case:
    scenario: str
    controller: str
    hbar: float
    payload_kg: float
    friction: float
    quantize: bool
    duration: float | None = None
    imperfection: str = "nominal"  # a kind of offline/imperfections.py, at the worst of its range


def cases(scenarios: Sequence[str], controllers: Sequence[str], grid: dict[str, Sequence[Any]]) -> list[Case]:
    out = []
    for s in scenarios:
        for kind in grid.get("imperfection", ("nominal",)):
            worst_of(s, kind)  # an unknown kind: refused before any run
        payloads = grid["payload_kg"] if load_setup(s).name == "platform" else (0.0,)
        for c in controllers:
            for h in grid["hbar"]:
                for p in payloads:
                    for f in grid["friction"]:
                        for q in grid["quantize"]:
                            for imp in grid.get("imperfection", ("nominal",)):
                                out.append(
                                    Case(
                                        s, c, float(h), float(p), float(f), bool(q), grid.get("duration"), imp
                                    )
                                )
    return out


def worst_of(scenario: str, kind: str) -> Imperfection:
    """The imperfection of that kind at the far end of its range in the table (the last listed)."""
    if kind == "nominal":
        return Imperfection("nominal", "nominal", 0.0)
    found = [i for i in imperfections(scenario) if i.kind == kind]
    if not found:
        kinds = sorted({i.kind for i in imperfections(scenario)})
        raise ValueError(f"unknown imperfection {kind!r}: expected one of {', '.join(kinds)}")
    if kind == "compliance":  # the lightest damped of the fastest mode below Nyquist (docs/controller.md 8o)
        return max(found, key=lambda i: (i.value < 500.0, i.value, -i.damping))
    return found[-1]


def run_case(case: Case) -> dict[str, Any]:
    """One closed-loop run of the case; its worst joint for every metric. Pure apart from the clock."""
    s = load_setup(case.scenario, "sampled")
    arm = s.arm
    plant = replace(
        arm,
        payload_mass=arm.payload_mass + case.payload_kg,
        viscous=tuple(case.friction * x for x in arm.viscous),
        coulomb=tuple(case.friction * x for x in arm.coulomb),
    )
    sc = replace(s.scenario, quantize=case.quantize)
    if case.duration is not None:
        sc = replace(sc, duration=case.duration)
    setup = replace(s, controller=replace(s.controller, hbar=case.hbar), plant_override=plant, scenario=sc)
    setup = apply(setup, worst_of(case.scenario, case.imperfection))
    tr = simulate(setup, case.controller, "sampled")
    m = metrics(tr)
    noise = dhat_noise_rms(tr)
    return {
        **asdict(case),
        "mse_after_1s": max(mse_after(tr)),
        "max_abs_error_after_1s": max(m["max_abs_error_after_1s"]),
        "torque_tv": max(m["torque_tv"]),
        "dhat_noise_rms": None if noise is None else max(noise),
        "stable": m["stable"],
        "wall_s": tr.wall_s,
    }


def make_executor(spec: str, jobs: int | None) -> tuple[Executor, Callable[[], None]]:
    """``process`` (local processes), ``dask:local`` (a local Dask cluster: what the test runs) or
    ``dask:ADDRESS`` (an existing scheduler, e.g. tcp://10.0.0.5:8786). Returns (executor, close)."""
    if spec == "process":
        ex = ProcessPoolExecutor(max_workers=jobs or os.cpu_count() or 1)
        return ex, lambda: ex.shutdown()
    if spec.startswith("dask:"):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ValueError("--executor dask:... needs Dask distributed (pip install distributed)") from None
        addr = spec[5:]
        if addr == "local":
            cluster = LocalCluster(n_workers=jobs or 2, threads_per_worker=1, processes=True)
            client = Client(cluster)

            def close() -> None:
                client.close()
                cluster.close()
        else:
            client = Client(addr)
            close = client.close
        return client.get_executor(), close
    raise ValueError(f"executor must be process, dask:local or dask:ADDRESS, got {spec!r}")


def run_sweep(
    all_cases: Iterable[Case],
    out_dir: str | Path,
    executor: str = "process",
    jobs: int | None = None,
    progress: Callable[[str], None] | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Run the cases on the executor; write DIR/sweep.json, DIR/sweep.md (and DIR/sweep.png)."""
    todo = list(all_cases)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ex, close = make_executor(executor, jobs)
    t0 = time.perf_counter()
    rows = []
    try:
        futs = [ex.submit(run_case, c) for c in todo]
        for i, f in enumerate(as_completed(futs), 1):
            r = f.result()
            rows.append(r)
            if progress:
                progress(
                    f"[{i}/{len(todo)}] {r['scenario']} {r['controller']} hbar {r['hbar']:g} payload "
                    f"{r['payload_kg']:g} kg friction x{r['friction']:g} quantized {r['quantize']}"
                    f" {r['imperfection']}: "
                    f"MSE after 1 s {r['mse_after_1s']:.2e}" + ("" if r["stable"] else " UNSTABLE")
                )
    finally:
        close()
    rows.sort(key=lambda r: tuple(str(r[k]) for k in ("scenario", "controller", "hbar", "payload_kg")))
    result = {"executor": executor, "cases": len(rows), "wall_s": time.perf_counter() - t0, "rows": rows}
    result["worst"] = worst(rows)
    (out / "sweep.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "sweep.md").write_text(format_sweep(result))
    if figures:
        from ndoarm.offline.figures import sweep_figure

        sweep_figure(rows, out / "sweep.png")
    return result


def worst(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per scenario and controller: each metric's worst case over the grid and where it was."""
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        key = f"{r['scenario']}/{r['controller']}"
        w = out.setdefault(key, {"unstable": 0})
        w["unstable"] += 0 if r["stable"] else 1
        for m in METRICS:
            v = r[m]
            if v is None:
                continue
            v = v if math.isfinite(v) else math.inf  # a diverged run (NaN) is the worst, not skipped
            if m not in w or v > w[m]["value"]:
                at = ("hbar", "payload_kg", "friction", "quantize", "imperfection")
                w[m] = {"value": v, "at": {k: r[k] for k in at}}
    return out


def format_sweep(result: dict[str, Any]) -> str:
    lines = [
        f"# Robustness sweep: {result['cases']} runs ({result['executor']}, {result['wall_s']:.0f} s)",
        "",
        "Worst case over hbar 0.8..1.2, payload 0..0.5 kg (platform), plant friction x0.7..1.3 and "
        "quantization on/off (and the imperfections asked for, each at the worst of its range); the worst"
        " joint of each run (docs/controller.md 5.7).",
        "",
        "| scenario / controller | MSE after 1 s (rad^2) | max abs e after 1 s (rad) | torque TV (N m/s) "
        "| D_hat noise (N m) | unstable runs | worst MSE at |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, w in result["worst"].items():

        def v(m: str, fmt: str, w: dict[str, Any] = w) -> str:
            return format(w[m]["value"], fmt) if m in w else "-"

        at = w["mse_after_1s"]["at"]
        where = (
            f"hbar {at['hbar']:g}, {at['payload_kg']:g} kg, friction x{at['friction']:g}, "
            f"{'quantized' if at['quantize'] else 'exact'}"
            + ("" if at.get("imperfection", "nominal") == "nominal" else f", {at['imperfection']}")
        )
        lines.append(
            f"| {key} | {v('mse_after_1s', '.2e')} | {v('max_abs_error_after_1s', '.2e')} "
            f"| {v('torque_tv', '.0f')} | {v('dhat_noise_rms', '.3f')} | {w['unstable']} | {where} |"
        )
    return "\n".join(lines) + "\n"
