"""The comparison at a common torque budget (issue 25 item 8, docs/controller.md "Torque budget"):
table.md and metrics.json give every comparison as configured and at the budget, the budgeted runs
saturate at it, and a run whose peak exceeds the motors' is flagged. Short scenarios (1.5 s)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ndoarm.cli import main as ndoctl
from ndoarm.offline import load_setup, metrics, run_comparison, simulate
from ndoarm.offline.budget import common_budget, flags, with_budget

from .conftest import CONFIGS

SHORT = "duration: 1.5, hold_s: 2.5, clean_step: {torque: [0, 0, 0]}"  # no clean-step run


def _config(tmp_path, base: str, controller: str = "", scenario: str = "") -> str:
    p = tmp_path / f"short-{base}.yaml"
    text = f"extends: {CONFIGS / (base + '.yaml')}\nscenario: {{{SHORT}{scenario}}}\n"
    p.write_text(text + (f"controller: {{{controller}}}\n" if controller else ""))
    return str(p)


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper")
    cfg = _config(d, "paper-sim")
    res = run_comparison(cfg, ("ndo-bgftsmc", "ctpd"), "sampled", d / "out", jobs=1, figures=False)
    return cfg, d / "out", res


def test_the_budget_is_the_proposed_laws_own_peak_where_the_scenario_has_no_clamp(paper):
    _, out, res = paper
    data = json.loads((out / "metrics.json").read_text())
    assert data == json.loads(json.dumps(res))  # what the call returned is what it wrote
    assert data["actuator_clamp"] is False and data["actuator_peak"] == [18.0, 18.0, 18.0]
    (name, b), *more = data["torque_budgets"].items()
    assert not more and name == "ndo-bgftsmc-peak"
    ndo = data["controllers"]["ndo-bgftsmc"]
    assert b["torque"] == ndo["peak_torque"]
    # ndo-bgftsmc is within its own peak (the same run); CT-PD is over it, and run again
    assert "ndo-bgftsmc" not in b["clamped"] and "run" in b["clamped"]["ctpd"]
    assert b["controllers"]["ndo-bgftsmc"]["mse"] == ndo["mse"]
    assert b["controllers"]["ctpd"]["mse"] != data["controllers"]["ctpd"]["mse"]
    # metrics.json says what its torque figures are, and each one it explains is in it
    for key in data["notes"]:
        assert key in data or key in ndo, key


def test_the_budgeted_runs_saturate_at_the_budget(paper):
    cfg, _, res = paper
    b = res["torque_budgets"]["ndo-bgftsmc-peak"]
    budget = b["torque"]
    free = res["controllers"]["ctpd"]["peak_torque"]
    assert all(p > 5.0 * lim for p, lim in zip(free, budget, strict=True)), (free, budget)
    at = b["controllers"]["ctpd"]
    assert at["peak_torque"] == pytest.approx(budget, rel=1e-12)  # it does reach the clamp
    # the trace itself: the same run, simulated here, never exceeds the budget on any joint
    tr = simulate(with_budget(load_setup(cfg, "sampled"), budget), "ctpd", "sampled")
    peak = np.abs(tr.tau).max(axis=0)
    assert np.all(peak <= np.asarray(budget)), (peak, budget)
    assert metrics(tr)["mse"] == at["mse"]
    assert at["peak_over_budget"] == pytest.approx([1.0, 1.0, 1.0], rel=1e-12)
    assert all(r > 5.0 for r in res["controllers"]["ctpd"]["peak_over_budget"])


def test_the_table_has_both_comparisons(paper):
    _, out, _ = paper
    table = (out / "table.md").read_text()
    assert table.index("## As configured (no actuator clamp)") < table.index(
        "## At a common torque budget of"
    )
    for section in table.split("## ")[1:]:
        assert "| ndo-bgftsmc |" in section and "| ctpd |" in section
        assert "| peak / budget | peak > actuator |" in section
    assert "Runs over the budget, run again clamped at it: ctpd (run" in table
    assert "use_motor_torque_limits: false" in table


def test_a_run_over_the_motors_peak_is_flagged_and_one_under_is_not(tmp_path):
    # the platform without its clamp, and a CT-PD stiff enough to ask for more than its motors give
    stiff = "torque_limit: inf, ctpd: {kp: 40000, kd: 400}"
    cfg = _config(tmp_path, "platform", stiff, ", use_motor_torque_limits: false")
    res = run_comparison(cfg, ("ndo-bgftsmc", "ctpd"), "sampled", tmp_path / "o", jobs=1, figures=False)
    assert res["actuator_clamp"] is False and res["actuator_peak"] == [18.0, 18.0, 7.0]
    ctl = res["controllers"]
    assert any(ctl["ctpd"]["over_actuator"]) and not any(ctl["ndo-bgftsmc"]["over_actuator"])
    configured, at_budget = _flag_columns((tmp_path / "o" / "table.md").read_text())
    assert configured["ctpd"].startswith("yes: j") and configured["ndo-bgftsmc"] == "no"
    # at the budget (ndo-bgftsmc's own peak, under the motors' here) CT-PD is within the motors too
    assert at_budget == {"ndo-bgftsmc": "no", "ctpd": "no"}


def _flag_columns(table: str) -> list[dict[str, str]]:
    """Each section's "peak > actuator" cell per controller."""
    out = []
    for section in table.split("\n## ")[1:]:
        lines = section.splitlines()
        head = next(i for i, r in enumerate(lines) if r.endswith("| peak > actuator |"))
        rows = lines[head + 2 : lines.index("", head)]
        out.append({r.split(" | ")[0][2:]: r.split(" | ")[-1][:-2] for r in rows})
    return out


def test_where_the_scenario_clamps_at_the_motors_the_budget_is_their_peak(tmp_path):
    cfg = _config(tmp_path, "platform", "ctpd: {kp: 40000, kd: 400}")
    res = run_comparison(cfg, ("ndo-bgftsmc", "ctpd"), "sampled", tmp_path / "o", jobs=1, figures=False)
    assert res["actuator_clamp"] is True
    b = res["torque_budgets"]["motors"]
    assert b["torque"] == [18.0, 18.0, 7.0] and b["clamped"] == {}  # every run is already within it
    for name, m in res["controllers"].items():
        assert not any(m["over_actuator"]), name  # clamped at the motors: never over them
        assert b["controllers"][name]["mse"] == m["mse"]
    assert any(r == pytest.approx(1.0) for r in res["controllers"]["ctpd"]["peak_over_budget"])
    table = (tmp_path / "o" / "table.md").read_text()
    assert "## As configured (the motors' peak torque)" in table and "none: every run above" in table


def test_the_budget_without_the_proposed_law_and_the_clamp_only_lowers():
    s = load_setup("paper-sim", "sampled")
    b = common_budget(s, {"ctpd": [3.0, 2.0, 1.0], "bgftsmc": [9.0, 9.0, 9.0]})
    assert b.name == "ctpd-peak" and b.torque == (3.0, 2.0, 1.0)
    assert common_budget(s, {"bgftsmc": [9.0] * 3, "ndo-bgftsmc": [1.0] * 3}).torque == (1.0, 1.0, 1.0)
    pl = load_setup("platform", "sampled")
    assert with_budget(pl, (100.0, 5.0, 100.0)).controller.torque_limit == (18.0, 5.0, 7.0)
    assert with_budget(s, (1.0, 2.0, 3.0)).controller.torque_limit == (1.0, 2.0, 3.0)
    f = flags([18.0, 18.0 * (1 + 1e-12), 19.0], [9.0, 9.0, 9.0], [18.0, 18.0, 18.0])
    assert f["over_actuator"] == [False, False, True]  # a clamped peak's rounding is not over
    assert f["peak_over_budget"] == pytest.approx([2.0, 2.0, 19.0 / 9.0])


def test_ndoctl_simulate_prints_both_tables(tmp_path, capsys):
    cfg = _config(tmp_path, "paper-sim")
    argv = ["simulate", "--scenario", cfg, "--controller", "ndo-bgftsmc,ctpd", "--no-figures", "--jobs", "1"]
    assert ndoctl([*argv, "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "## At a common torque budget of" in out and "peak > actuator" in out
