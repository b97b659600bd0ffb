"""Issue 12's acceptance in the offline simulator's sampled mode (1 kHz, one-sample-old replies, MIT-mode
quantization), with the controller objects the daemon runs: docs/controller.md 5.5."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ndoarm.control.controllers import PAPER_COMPARISON
from ndoarm.control.gains import ContactConfig
from ndoarm.offline.compare import run_comparison
from ndoarm.offline.metrics import metrics
from ndoarm.offline.response import clean_step, dhat_noise_rms, hold_chatter, mse_after
from ndoarm.offline.scenario import load_setup
from ndoarm.offline.simulate import simulate, torque_lsb
from ndoarm.offline.trace import Trace

_RUNS: dict[str, dict] = {}


def _comparison(name, tmp_path_factory):
    if name not in _RUNS:
        out = tmp_path_factory.mktemp(name)
        _RUNS[name] = run_comparison(name, list(PAPER_COMPARISON), "sampled", out, jobs=2, figures=False)
    return _RUNS[name]


@pytest.fixture(scope="module", params=["paper-sim", "platform"])
def sampled(request, tmp_path_factory):
    return request.param, _comparison(request.param, tmp_path_factory)


def test_the_one_sample_lag_was_the_whole_tracking_error_and_prediction_removes_it():
    """Finding 1 of issue 12: without the prediction, MSE after 1 s is (T qd_d)^2 / 2 = 5.0e-7 on every
    joint (the arm one sample ahead of its reference); with it (8g), at most 1e-7."""
    for name in ("paper-sim", "platform"):
        s = load_setup(name, "sampled")
        off = replace(s, controller=replace(s.controller, delay_compensation=False))
        lagging = mse_after(simulate(off, "ndo-bgftsmc", "sampled"))
        assert all(4.0e-7 < m < 6.5e-7 for m in lagging), (name, lagging)
        assert all(m <= 1e-7 for m in mse_after(simulate(s, "ndo-bgftsmc", "sampled"))), name


def test_ndo_bgftsmc_tracks_within_1e7_and_quietly(sampled):
    name, res = sampled
    m = res["controllers"]["ndo-bgftsmc"]
    assert all(x <= 1e-7 for x in m["mse_after_1s"]), m["mse_after_1s"]
    assert all(x <= 0.5 for x in m["dhat_noise_rms"]), m["dhat_noise_rms"]
    if name == "paper-sim":
        assert all(x <= 1000.0 for x in m["torque_tv"]), m["torque_tv"]
    assert m["stable"]


def test_ndo_bgftsmc_leads_every_ablation_after_the_start_up(sampled):
    """Issue 12: first on mse_after_1s on every joint, BGFTSMC (no observer) included: on the yaw joint
    that takes the prior's D_hat filter (prior_bandwidth, 5.5) and the position innovation (8l).
    Except paper-sim's yaw joint against BGFTSMC since the stick-slip plant (eq. 2.3a, issue 25): 2.03e-9
    against BGFTSMC's 1.82e-9 (with the sgn plant 6.5e-10 against 1.3e-9); a finding, left to the
    comparison (docs/results/2026-12-22-plant-cost.md), not tuned away."""
    name, res = sampled
    ctl = res["controllers"]
    ref = ctl["ndo-bgftsmc"]["mse_after_1s"]
    for other in ("bgftsmc", "ndo-lsmc", "ndo-nftsmc"):
        joints = (1, 2) if (name, other) == ("paper-sim", "bgftsmc") else (0, 1, 2)
        assert all(ref[j] < ctl[other]["mse_after_1s"][j] for j in joints), other


def test_the_position_innovation_lowers_tracking_error_and_estimate_noise():
    """8l, measured on paper-sim (docs/controller.md 5.5): with position_gain (0.01) the estimate uses
    the position replies too, which cross cells every sample in motion; without it, the velocity cell
    alone tells the observer about the motion."""
    s = load_setup("paper-sim", "sampled")
    assert s.controller.observer.position_gain > 0.0
    ob = replace(s.controller.observer, position_gain=0.0)
    off = replace(s, controller=replace(s.controller, observer=ob))
    on_tr, off_tr = simulate(s, "ndo-bgftsmc", "sampled"), simulate(off, "ndo-bgftsmc", "sampled")
    on_n, off_n = dhat_noise_rms(on_tr), dhat_noise_rms(off_tr)
    on_m, off_m = mse_after(on_tr), mse_after(off_tr)
    print(f"D_hat noise {off_n} -> {on_n} N m, MSE after 1 s {off_m} -> {on_m}")
    assert all(a < b / 1.3 for a, b in zip(on_n, off_n, strict=True)), (on_n, off_n)
    assert all(a < b for a, b in zip(on_m, off_m, strict=True)), (on_m, off_m)


def test_hold_chatter_counts_only_the_swings_a_torque_frame_can_carry():
    """5.5: the motor is sent the torque in steps of its frame's LSB. A residual that wiggles within half
    an LSB of its mean does not change the code sent: no crossing (the raw count keeps every sign
    change); a swing of one LSB either side is a crossing each way."""
    t = np.arange(3001) * 1e-3
    lsb = 36.0 / 4095  # AK80-9: 12 bits over +-18 N m
    tiny = 0.2 * lsb * np.sign(np.sin(2 * np.pi * 100 * t + 0.1))  # 200 sign changes a second
    swing = lsb * np.sign(np.sin(2 * np.pi * 5 * t + 0.1))  # 10 a second
    z = np.zeros((t.size, 3))
    tr = Trace("x", "sampled", t, z, z, z, z, np.stack([tiny, swing, tiny + swing], 1), z, z, z, True, 0.0)
    h = hold_chatter(tr, (lsb, lsb, lsb))
    assert h[0]["sign_changes_per_s"] == 0 and h[0]["sign_changes_raw_per_s"] > 150, h[0]
    assert h[1]["sign_changes_per_s"] == pytest.approx(10, abs=1), h[1]
    assert h[2]["sign_changes_per_s"] == pytest.approx(10, abs=1), h[2]
    assert torque_lsb(load_setup("platform", "sampled")) == pytest.approx((lsb, lsb, 20.0 / 4095), rel=1e-6)


def test_platform_clean_step_and_hold_meet_their_targets(tmp_path_factory):
    """Met on the platform; paper-sim's clean step misses on joints 2 and 3 (docs/controller.md 5.5)."""
    m = _comparison("platform", tmp_path_factory)["controllers"]["ndo-bgftsmc"]
    for j, c in enumerate(m["clean_step"]):  # settling is on the 1 ms grid: 40 ms is 0.04 + 4e-17
        assert round(c["settling_s"], 9) <= 0.04 and c["overshoot_pct"] <= 5.0, (j, c)
    for j, h in enumerate(m["hold_chatter"]):
        assert h["sign_changes_per_s"] <= 50 and h["peak_to_peak"] <= 0.1, (j, h)


def _step(sc):
    return sc.clean_step_time, sc.clean_step_torque


@pytest.mark.parametrize("name", ["paper-sim", "platform"])
def test_robust_to_friction_mis_identification_and_model_error(name):
    """Issue 12: feed-forward 20 % off or hbar 0.9..1.1: stable, and MSE after 1 s, torque TV (paper-sim)
    and D_hat noise within 2x of their targets. Before the Coulomb adaptation (8k) paper-sim's +20 %
    gave 1.7e-7 / 1.6e-8 / 2.4e-7. On the platform also the clean step and the hold, within 2x."""
    s = load_setup(name, "sampled")
    f = s.controller.friction_ff
    cases = [
        replace(f, coulomb=tuple(k * x for x in f.coulomb), viscous=tuple(k * x for x in f.viscous))
        for k in (0.8, 1.2)
    ]
    for c in [replace(s.controller, friction_ff=x) for x in cases] + [
        replace(s.controller, hbar=h) for h in (0.9, 1.1)
    ]:
        tr = simulate(replace(s, controller=c), "ndo-bgftsmc", "sampled")
        case = (c.hbar, c.friction_ff)
        assert all(m <= 2e-7 for m in mse_after(tr)), (case, mse_after(tr))
        assert all(x <= 1.0 for x in dhat_noise_rms(tr)), case
        if name == "paper-sim":
            assert all(x <= 2000.0 for x in metrics(tr)["torque_tv"]), case
            continue  # its clean step misses even at the nominal model (docs/controller.md 5.5)
        sc = s.scenario
        setup = replace(s, controller=c)
        step = clean_step(simulate(setup, "ndo-bgftsmc", "sampled", variant="clean_step"), *_step(sc))
        assert all(x["settling_s"] <= 0.08 and x["overshoot_pct"] <= 10.0 for x in step), (case, step)
        hold = hold_chatter(simulate(setup, "ndo-bgftsmc", "sampled", variant="hold"), torque_lsb(s))
        assert all(h["sign_changes_per_s"] <= 100 and h["peak_to_peak"] <= 0.2 for h in hold), (case, hold)


def _contact_setup(name, thresholds):
    s = load_setup(name, "sampled")
    cfg = replace(s.controller, contact=ContactConfig(enabled=True, threshold=thresholds, cycles=3))
    return replace(s, controller=cfg)


@pytest.mark.parametrize(
    "name, thresholds", [("platform", (0.03, 0.1, 0.02)), ("paper-sim", (5.0, 6.0, 2.5))]
)
def test_a_contact_of_20_percent_of_peak_torque_is_found_within_20_ms(name, thresholds):
    """Found in every run, within 20 ms in the median of three runs whose starts differ by 1.7 urad
    (below a reply LSB): the quantized loop takes one of a few discrete histories, and on the platform's
    yaw the delay is 18 ms in most and 21 ms in some, before issue 26 and after it alike (1 of 6 starts
    each; docs/results/control-imperfections.md)."""
    s0 = _contact_setup(name, thresholds)
    tr = simulate(s0, "ndo-bgftsmc", "sampled")
    peak = np.abs(tr.tau[tr.t >= 0.245]).max(axis=0)
    starts = [tuple(x + k * 1.7e-6 for x in s0.scenario.q0) for k in range(3)]
    for j in range(3):
        for sign in (1.0, -1.0):
            step = [0.0, 0.0, 0.0]
            step[j] = sign * 0.2 * float(peak[j])
            delays = []
            for q0 in starts:
                sc = replace(s0.scenario, clean_step_torque=tuple(step), q0=q0)
                got = simulate(replace(s0, scenario=sc), "ndo-bgftsmc", "sampled", variant="clean_step")
                hits = [c for c in got.contacts if c[0] >= sc.clean_step_time and c[1] == j]
                assert hits, (j, sign, q0, got.contacts[:3])
                delays.append(hits[0][0] - sc.clean_step_time)
            assert sorted(delays)[1] <= 0.020, (j, sign, delays)


def test_no_false_contact_in_60_s_of_the_paper_trajectory_on_the_platform():
    s = _contact_setup("platform", (0.03, 0.1, 0.02))
    s = replace(s, scenario=replace(s.scenario, duration=60.0))
    assert simulate(s, "ndo-bgftsmc", "sampled").contacts == []


def test_no_false_contact_in_60_s_with_a_0_3_kg_payload_the_model_does_not_know():
    """Issue 12's acceptance: the payload triples the shoulder's inertia and adds ~1 N m of gravity the
    model lacks; the observer's error then moves 0.1-0.2 N m at 2 Hz (more than the thresholds set for
    the unloaded arm). Before the noise floor (8j) this gave 57 false contacts."""
    s = _contact_setup("platform", (0.03, 0.1, 0.02))
    s = replace(
        s,
        plant_override=replace(s.arm, payload_mass=s.arm.payload_mass + 0.3),
        scenario=replace(s.scenario, duration=60.0),
    )
    assert simulate(s, "ndo-bgftsmc", "sampled").contacts == []


def test_continuous_mode_still_runs_the_papers_observer():
    s = load_setup("paper-sim", "continuous")
    assert s.controller.observer.kind == "paper" and not s.controller.friction_ff.active


def test_a_recording_is_re_timed_by_one_cycle_and_judged_like_a_simulation():
    """A daemon's recording carries at cycle k the reply to command k-1 (the state at t_{k-1}); the HIL
    experiment judges it with the offline metrics (offline/recording.py)."""
    from ndoarm.offline.metrics import metrics
    from ndoarm.offline.recording import trace_from_recording
    from ndoarm.offline.response import reversal

    t = np.arange(0.0, 12.0, 1e-3)
    d = {"t": t}
    for j in (1, 2, 3):
        d |= {f"q{j}": np.sin(t - 1e-3), f"qd{j}": np.cos(t - 1e-3), f"q_ref{j}": np.sin(t)}
        d |= {f"qd_ref{j}": np.cos(t), f"tau{j}": np.cos(t), f"dhat{j}": 0 * t, f"s{j}": 0 * t}
    tr = trace_from_recording(d, "x", 0.5, 9.3, 1e-3)
    assert max(mse_after(tr)) < 1e-9  # one cycle late as recorded, on time once re-timed
    m = metrics(tr)  # D is unknown in a recording: no step metric, no error
    assert m["ndo_settling_s"] is None and m["stable"]
    assert all(abs(x) <= 1.0 for x in reversal(tr)["reversal_response_ms"])
