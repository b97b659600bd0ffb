"""The paper's comparison, reproduced by the offline simulator in both modes (issue "controller core")."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from ndoarm.cli import main as ndoctl
from ndoarm.offline import load_setup, metrics, run_comparison, simulate

from .conftest import CONFIGS

OTHERS = ("bgftsmc", "ndo-lsmc", "ndo-nftsmc", "ctpd")
ALL = ("ndo-bgftsmc", *OTHERS)


@pytest.fixture(scope="module")
def paper_sampled(tmp_path_factory):
    return run_comparison("paper-sim", ALL, "sampled", tmp_path_factory.mktemp("ps"), jobs=2)


@pytest.fixture(scope="module")
def paper_continuous(tmp_path_factory):
    return run_comparison(
        "paper-sim", ALL, "continuous", tmp_path_factory.mktemp("pc"), jobs=2, figures=False
    )


@pytest.fixture(scope="module")
def platform_sampled(tmp_path_factory):
    return run_comparison("platform", ALL, "sampled", tmp_path_factory.mktemp("pl"), jobs=2, figures=False)


def _lowest_mse(result):
    c = result["controllers"]
    for other in ("bgftsmc", "ndo-lsmc", "ndo-nftsmc"):
        for j in range(3):
            assert c["ndo-bgftsmc"]["mse"][j] < c[other]["mse"][j], (
                other,
                j,
                c["ndo-bgftsmc"]["mse"],
                c[other]["mse"],
            )


def test_paper_sampled_ndo_bgftsmc_lowest_mse_and_all_stable(paper_sampled):
    _lowest_mse(paper_sampled)
    for name, m in paper_sampled["controllers"].items():
        assert m["stable"], name


def test_paper_continuous_ndo_bgftsmc_lowest_mse(paper_continuous):
    _lowest_mse(paper_continuous)
    m = paper_continuous["controllers"]["ndo-bgftsmc"]
    # the reconstruction's reference figures (docs/controller.md section 4), to 10 %
    for got, ref in zip(m["mse"], (2.71e-6, 3.96e-6, 2.64e-6), strict=True):
        assert got == pytest.approx(ref, rel=0.1)


def test_paper_continuous_ndo_settles_within_40ms_on_every_joint(paper_continuous):
    for name in ("ndo-bgftsmc",):
        settle = paper_continuous["controllers"][name]["ndo_settling_s"]
        assert all(s is not None and 0.0 < s <= 0.04 for s in settle), settle


def test_platform_sampled_all_stable_and_ndo_bgftsmc_lowest(platform_sampled):
    _lowest_mse(platform_sampled)
    for name, m in platform_sampled["controllers"].items():
        assert m["stable"], name
        lim = (18.0, 18.0, 7.0)
        assert all(p <= lim[j] + 1e-9 for j, p in enumerate(m["peak_torque"])), (name, m["peak_torque"])


def test_overshoot_reported_for_both_gain_structures():
    setup = load_setup("paper-sim", "continuous")
    out = {}
    for structure in ("lower-triangular", "diagonal"):
        cfg = replace(setup.controller, observer=replace(setup.controller.observer, structure=structure))
        m = metrics(simulate(replace(setup, controller=cfg), "ndo-bgftsmc", "continuous"))
        out[structure] = m["ndo_overshoot_pct"]
        assert all(v is not None for v in out[structure])
    # the lower-triangular L couples joint 1's error into joint 2 (docs/controller.md: 33 %)
    assert out["lower-triangular"][1] > 20.0
    assert max(out["diagonal"]) < 10.0


def test_outputs_metrics_table_and_figures(paper_sampled, tmp_path):
    res = run_comparison("paper-sim", ("ndo-bgftsmc", "bgftsmc"), "sampled", tmp_path, jobs=1)
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data["scenario"] == "paper-sim" and data["mode"] == "sampled"
    for name in ("ndo-bgftsmc", "bgftsmc"):
        m = data["controllers"][name]
        for key in ("mse", "rms", "max_abs_error_after_1s", "peak_torque", "torque_tv"):
            assert len(m[key]) == 3
    assert data["controllers"]["bgftsmc"]["ndo_settling_s"] is None
    assert len(data["controllers"]["ndo-bgftsmc"]["ndo_overshoot_pct"]) == 3
    # same physics as the 5-controller run: deterministic
    assert data["controllers"]["ndo-bgftsmc"]["mse"] == paper_sampled["controllers"]["ndo-bgftsmc"]["mse"]
    table = (tmp_path / "table.md").read_text()
    assert "| ndo-bgftsmc |" in table and "| bgftsmc |" in table and "%" in table
    for fig in (
        "fig3_disturbance",
        "fig4_compensated_torque",
        "fig5_torques",
        "fig6_position",
        "fig8_errors",
    ):
        assert (tmp_path / f"{fig}.png").stat().st_size > 10_000
    assert res["controllers"]["ndo-bgftsmc"]["stable"]


def test_disturbance_step_variant_changes_bgftsmc_not_stability(tmp_path):
    setup = load_setup("paper-sim", "sampled")
    base = metrics(simulate(setup, "bgftsmc", "sampled"))
    step = metrics(simulate(setup, "bgftsmc", "sampled", with_step=True))
    assert step["stable"] and step["mse"] != base["mse"]


def test_cli_errors_have_exit_code_2(tmp_path, capsys):
    assert ndoctl(["simulate", "--controller", "pid", "--out", str(tmp_path)]) == 2
    assert "unknown controller 'pid'" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("arm: {link_masses: [1, 1, 1]}\n")
    assert ndoctl(["simulate", "--scenario", str(bad), "--out", str(tmp_path)]) == 2
    assert "arm.link_lengths: missing" in capsys.readouterr().err


@pytest.mark.parametrize("scenario", ["paper-sim", "platform"])
def test_the_2khz_plant_keeps_every_mse_within_1pct_of_the_10khz_reference(scenario):
    """The sampled mode's plant integrator (issue 15): 2 kHz RK4 instead of 10 kHz, MSE within 1 %."""
    import numpy as np

    s = load_setup(scenario, "sampled")
    assert s.scenario.plant_rate_hz == 2000.0
    ref = replace(s, scenario=replace(s.scenario, plant_rate_hz=10000.0))
    for name in ALL:
        fast, slow = simulate(s, name, "sampled"), simulate(ref, name, "sampled")
        m_fast = np.mean((fast.q - fast.q_ref) ** 2, axis=0)
        m_slow = np.mean((slow.q - slow.q_ref) ** 2, axis=0)
        assert np.all(np.abs(m_fast / m_slow - 1.0) < 0.01), (name, m_fast, m_slow)


def test_the_continuous_mode_coarse_steps_keep_every_mse_within_1_percent():
    """The continuous mode's stepping (issue 15, docs/controller.md 3.2): 2 x 1e-4 s away from velocity
    reversals, sticking and (for sgn reaching laws) sliding-variable sign changes; eq. 31's MSE of every
    controller within 1 % of the fixed 1e-4 s RK4 reference."""
    s = load_setup("paper-sim", "continuous")
    assert s.scenario.continuous_coarsen == 2
    ref = replace(s, scenario=replace(s.scenario, continuous_coarsen=1))
    for name in ALL:
        fast, slow = simulate(s, name, "continuous"), simulate(ref, name, "continuous")
        m_fast, m_slow = metrics(fast)["mse"], metrics(slow)["mse"]
        assert all(abs(a / b - 1.0) < 0.01 for a, b in zip(m_fast, m_slow, strict=True)), (name, m_fast)
        assert len(slow.t) == 100001
        if name in ("ndo-bgftsmc", "bgftsmc"):
            assert len(fast.t) < 0.6 * len(slow.t)  # it does take the coarse steps


def test_simulate_says_why_it_exits_1(tmp_path, capsys):
    wild = tmp_path / "wild.yaml"  # a PD at its bounds (wn T = kd T = 1): the 1 kHz loop diverges
    wild.write_text(
        f"extends: {CONFIGS / 'paper-sim.yaml'}\ncontroller: {{ctpd: {{kp: 1000000, kd: 1000}}}}\n"
    )
    rc = ndoctl(
        ["simulate", "--scenario", str(wild), "--controller", "ctpd", "--no-figures", "--out", str(tmp_path)]
    )
    err = capsys.readouterr().err
    assert rc == 1 and "sampled mode: ctpd not stable" in err and "metrics.json" in err, err
