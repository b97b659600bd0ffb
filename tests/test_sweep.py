"""ndoctl simulate --sweep (issue 15): the grid, what each factor changes, the outputs, and the same
sweep through local processes and through a (local) Dask cluster's concurrent.futures executor."""

from __future__ import annotations

import json
import math

import pytest

from ndoarm.cli import main as ndoctl
from ndoarm.offline.sweep import Case, cases, make_executor, run_case, run_sweep

SMALL = {
    "hbar": (0.9, 1.1),
    "payload_kg": (0.0, 0.5),
    "friction": (1.0,),
    "quantize": (True,),
    "duration": 2.0,
}


def test_the_grid_puts_payload_on_the_platform_only():
    got = cases(["paper-sim", "platform"], ["ndo-bgftsmc", "ndo-lsmc"], SMALL)
    paper = [c for c in got if c.scenario == "paper-sim"]
    plat = [c for c in got if c.scenario == "platform"]
    assert len(paper) == 2 * 2 * 1 and {c.payload_kg for c in paper} == {0.0}
    assert len(plat) == 2 * 2 * 2 and {c.payload_kg for c in plat} == {0.0, 0.5}


def test_each_factor_changes_the_run():
    base = Case("platform", "ndo-bgftsmc", 0.98, 0.0, 1.0, True, 2.0)
    ref = run_case(base)
    assert ref["stable"] and ref["mse_after_1s"] < 1e-7
    heavy = run_case(Case("platform", "ndo-bgftsmc", 0.98, 0.5, 1.0, True, 2.0))
    assert heavy["mse_after_1s"] > ref["mse_after_1s"]  # the model does not know the payload
    exact = run_case(Case("platform", "ndo-bgftsmc", 0.98, 0.0, 1.0, False, 2.0))
    assert exact["dhat_noise_rms"] < ref["dhat_noise_rms"]  # no quantization, less noise
    off = run_case(Case("platform", "ndo-bgftsmc", 0.8, 0.0, 1.3, True, 2.0))
    assert off["mse_after_1s"] != ref["mse_after_1s"]


def _rows(res):
    return sorted(
        (r["scenario"], r["controller"], r["hbar"], r["payload_kg"], r["mse_after_1s"]) for r in res["rows"]
    )


def test_the_sweep_runs_the_same_through_processes_and_a_dask_cluster(tmp_path):
    todo = cases(["platform"], ["ndo-bgftsmc"], SMALL)
    local = run_sweep(todo, tmp_path / "p", "process", jobs=2, figures=True)
    for f in ("sweep.json", "sweep.md", "sweep.png"):
        assert (tmp_path / "p" / f).stat().st_size > 100
    w = local["worst"]["platform/ndo-bgftsmc"]
    assert w["mse_after_1s"]["at"]["payload_kg"] == 0.5 and w["unstable"] == 0
    assert json.loads((tmp_path / "p" / "sweep.json").read_text())["cases"] == len(todo)
    dask = run_sweep(todo, tmp_path / "d", "dask:local", jobs=2, figures=False)
    assert _rows(dask) == _rows(local)  # the simulation is deterministic: the same numbers


def test_a_bad_executor_is_named():
    with pytest.raises(ValueError, match="executor must be process, dask:local or dask:ADDRESS, got 'mpi'"):
        make_executor("mpi", 1)


def test_the_cli_sweep_and_its_errors(tmp_path, capsys):
    out = tmp_path / "s"
    argv = [
        "simulate",
        "--sweep",
        "--scenario",
        "paper-sim",
        "--controller",
        "ndo-bgftsmc",
        "--out",
        str(out),
    ]
    small = ["--hbar", "1.0", "--friction", "1.0", "--quantize", "on", "--duration", "1.5", "--no-figures"]
    assert ndoctl([*argv, *small]) == 0
    assert "paper-sim/ndo-bgftsmc" in capsys.readouterr().out
    assert ndoctl([*argv, *small, "--executor", "mpi"]) == 2
    assert "executor must be" in capsys.readouterr().err
    assert ndoctl(["simulate", "--scenario", "both", "--out", str(out)]) == 2
    assert "--scenario both is for --sweep" in capsys.readouterr().err


def test_the_sweep_crosses_the_imperfections_each_at_the_worst_of_its_range(capsys, tmp_path):
    imps = ("nominal", "ripple", "backlash")
    grid = {**SMALL, "hbar": (0.98,), "payload_kg": (0.0,), "imperfection": imps}
    got = cases(["platform"], ["ndo-bgftsmc"], grid)
    assert [c.imperfection for c in got] == list(imps)
    res = run_sweep(got, tmp_path / "s", "process", jobs=2, figures=False)
    runs = {r["imperfection"]: r for r in res["rows"]}
    assert runs["ripple"]["mse_after_1s"] > 10 * runs["nominal"]["mse_after_1s"]  # the 5 % ripple
    assert runs["backlash"]["mse_after_1s"] > 100 * runs["nominal"]["mse_after_1s"]  # 3 mrad: (1.5 mrad)^2
    worst = max(runs.values(), key=lambda r: r["mse_after_1s"])["imperfection"]  # the 5 % ripple's
    assert res["worst"]["platform/ndo-bgftsmc"]["mse_after_1s"]["at"]["imperfection"] == worst != "nominal"
    assert f", {worst} |" in (tmp_path / "s" / "sweep.md").read_text()  # the table names it
    with pytest.raises(ValueError, match="unknown imperfection 'wobble': expected one of"):
        cases(["platform"], ["ndo-bgftsmc"], {**grid, "imperfection": ("wobble",)})
    argv = ["simulate", "--sweep", "--scenario", "platform", "--controller", "ndo-bgftsmc"]
    small = ["--hbar", "1.0", "--friction", "1.0", "--quantize", "on", "--duration", "1.5", "--no-figures"]
    assert ndoctl([*argv, *small, "--out", str(tmp_path), "--imperfection", "nominal,wobble"]) == 2
    assert "unknown imperfection 'wobble'" in capsys.readouterr().err


def test_a_diverged_run_is_the_worst_case_whichever_order_the_runs_come_in():
    from ndoarm.offline.sweep import worst

    base = {"scenario": "p", "controller": "c", "hbar": 1.0, "payload_kg": 0.0, "friction": 1.0}
    base |= {"quantize": True, "imperfection": "nominal", "max_abs_error_after_1s": 0.1, "torque_tv": 1.0}
    ok = {**base, "mse_after_1s": 1e-6, "dhat_noise_rms": 0.1, "stable": True}
    bad = {**base, "mse_after_1s": math.nan, "dhat_noise_rms": math.nan, "stable": False, "hbar": 1.2}
    for rows in ([ok, bad], [bad, ok]):
        w = worst(rows)["p/c"]
        assert w["mse_after_1s"]["value"] == math.inf and w["mse_after_1s"]["at"]["hbar"] == 1.2
        assert w["unstable"] == 1
