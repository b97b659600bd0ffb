"""A real arm's imperfections in the true plant (docs/controller.md 2.3b-c; issue 26): static friction
above Coulomb (Stribeck) and a position-dependent torque ripple, in control/plant.py (the offline sampled
mode and the simulated arm alike), and what the controller makes of them. Pure, no bus."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from ndoarm.config import ConfigError
from ndoarm.control import adapt
from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.control.gains import ContactConfig, parse_controller
from ndoarm.control.model import ArmParams, consts
from ndoarm.control.options import RippleFfConfig
from ndoarm.control.params import parse_arm
from ndoarm.control.plant import plant_accel, ripple_torque, rk4_hold, slip_friction
from ndoarm.control.ripple import RippleLearner
from ndoarm.offline.imperfections import Imperfection, ahead, apply, imperfections, ripple_cycles, run_one
from ndoarm.offline.response import mse_after
from ndoarm.offline.scenario import load_setup
from ndoarm.offline.simulate import late_pattern, simulate


def _yaw(arm: ArmParams, **kw) -> ArmParams:
    """No gravity, pitch joints horizontal: the yaw joint alone moves (test_plant.py's set-up)."""
    return replace(arm, gravity=0.0, **kw)


def _m11(arm: ArmParams) -> float:
    k = consts(arm)
    return k.I1 + k.a + k.b + k.c  # M11 at q2 = q3 = 0


def test_a_static_level_above_coulomb_holds_a_joint_that_coulomb_alone_would_let_go(platform_arm):
    arm = _yaw(platform_arm, static_ratio=(1.5, 1.0, 1.0))
    fc = arm.coulomb[0]
    x0 = (0.2, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert rk4_hold(arm, x0, (1.4 * fc, 0.0, 0.0), 1e-3, 100) == x0  # within F_s: stuck, no creep
    assert plant_accel(_yaw(platform_arm), x0, (1.4 * fc, 0.0, 0.0))[0] == (1, 0, 0)  # F_s = F_c: slips
    mode, acc = plant_accel(arm, x0, (1.6 * fc, 0.0, 0.0))
    assert mode == (1, 0, 0)
    assert acc[0] == pytest.approx(0.1 * fc / _m11(arm))  # broken away: F_s itself at v = 0 (2.3b)


def test_the_stribeck_friction_falls_from_the_static_level_to_coulomb_with_speed():
    eta, fc, fs, vs = 0.05, 0.2, 0.3, 0.02
    assert slip_friction(eta, fc, fs, 0.0, 1, vs) == pytest.approx(fs)
    assert slip_friction(eta, fc, fs, vs, 1, vs) == pytest.approx(eta * vs + fc + (fs - fc) / math.e)
    assert slip_friction(eta, fc, fs, -0.5, -1, vs) == pytest.approx(-eta * 0.5 - fc, abs=1e-12)
    assert slip_friction(eta, fc, fc, 0.01, 1, vs) == eta * 0.01 + fc  # none above Coulomb: 2.3a


def test_the_ripple_adds_its_position_dependent_torque_to_the_command(platform_arm):
    ripple = {"ripple": (0.36, 0.0, 0.0), "ripple_cycles": (189.0, 0.0, 0.0)}
    arm = _yaw(platform_arm, coulomb=(0.0, 0.2, 0.1), **ripple)
    q = 0.0123
    want = 0.36 * math.sin(189.0 * q)
    assert ripple_torque(arm, (q, 0.0, 0.0)) == pytest.approx((want, 0.0, 0.0))
    x = (q, 0.0, 0.0, 0.3, 0.0, 0.0)
    _, acc = plant_accel(arm, x, (0.0, 0.0, 0.0))
    _, base = plant_accel(replace(arm, ripple=(0.0, 0.0, 0.0)), x, (0.0, 0.0, 0.0))
    assert acc[0] - base[0] == pytest.approx(want / _m11(arm))


def test_the_imperfections_are_config_keys_off_by_default_and_checked():
    d = {"link_masses": [0.2, 0.52, 0.1], "link_lengths": [0.08, 0.19, 0.14], "yaw_inertia": 1e-4}
    arm = parse_arm(d)
    assert arm.static_ratio == (1.0, 1.0, 1.0) and arm.ripple == (0.0, 0.0, 0.0)
    on = parse_arm(
        {
            **d,
            "friction": {"coulomb": [0.2, 0.2, 0.1], "static_ratio": [1.5, 1.2, 1.0]},
            "ripple": {"amplitude": [0.36, 0.36, 0.14], "cycles": [189, 189, 140]},
        }
    )
    assert on.static == pytest.approx((0.3, 0.24, 0.1)) and on.ripple_cycles == (189.0, 189.0, 140.0)
    with pytest.raises(ConfigError, match=r"arm\.friction\.static_ratio"):
        parse_arm({**d, "friction": {"static_ratio": [0.5, 1.0, 1.0]}})  # below Coulomb: not static
    with pytest.raises(ConfigError, match=r"arm\.ripple\.amplitude"):
        parse_arm({**d, "ripple": {"amplitude": [-1.0, 0.0, 0.0]}})
    assert load_setup("platform").arm.static_ratio == (1.0, 1.0, 1.0)  # the shipped plants have none


def _adapted(static_ratio: float) -> list[float]:
    """The Coulomb coefficients NDO-BGFTSMC's reversal adaptation (8k) ends with on paper-sim, whose
    joints reverse twice in the 6 s run, with static friction static_ratio x Coulomb."""
    s = load_setup("paper-sim")
    plant = replace(s.arm, static_ratio=(static_ratio,) * 3)
    s = replace(s, plant_override=plant, scenario=replace(s.scenario, duration=6.0))
    learned: list[list[float]] = [[], [], []]
    orig = adapt.CoulombAdapter._adapt

    def spy(self, i, d):
        a = orig(self, i, d)
        learned[i].append(a.new)
        return a

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(adapt.CoulombAdapter, "_adapt", spy)
        simulate(s, "ndo-bgftsmc", "sampled")
    assert all(learned), learned  # every joint adapted at its reversals
    return [x[-1] for x in learned]


def test_the_reversal_adaptation_learns_coulomb_friction_not_the_stiction_above_it():
    """Before (D'_a read at the break-away): 35.3 / 22.0 / 17.7 N m against a true 30 / 22 / 15."""
    true = load_setup("paper-sim").arm.coulomb
    for learned, fc in zip(_adapted(1.5), true, strict=True):
        assert learned == pytest.approx(fc, rel=0.03)


@pytest.mark.parametrize("kind", ["static", "ripple", "payload", "late", "compliance", "backlash"])
def test_each_imperfection_of_the_table_changes_the_run_and_keeps_the_model(kind):
    s = load_setup("platform")
    imp = next(i for i in imperfections("platform") if i.kind == kind)
    out = apply(s, imp)
    assert out.arm == s.arm  # the controller's model does not learn of it
    nominal = run_one(("platform", Imperfection("nominal", "nominal", 0.0), "ndo-bgftsmc", 0, 2.0))
    got = run_one(("platform", imp, "ndo-bgftsmc", 0, 2.0))
    assert got["stable"] and got["mse"] != nominal["mse"]
    assert max(got["mse"]) > max(nominal["mse"])  # each makes tracking worse, none better


def test_the_late_replies_are_the_daemons_stale_cycles_seeded():
    s = load_setup("platform")
    sc = replace(s.scenario, duration=1.0, late_replies=0.2, seed=7)
    a = simulate(replace(s, scenario=sc), "ndo-bgftsmc", "sampled")
    b = simulate(replace(s, scenario=sc), "ndo-bgftsmc", "sampled")
    zero = (a.tau == 0.0).all(axis=1)
    share = zero[1:].mean()  # a cycle is stale when any of the three replies is late: 1 - 0.8^3
    assert 0.4 < share < 0.6 and (a.tau == b.tau).all()  # the same seed, the same cycles


def test_ahead_names_each_joint_where_ndo_bgftsmc_is_not_below_ndo_lsmc():
    rows = [
        {"scenario": "p", "case": "c", "controller": "ndo-bgftsmc", "mse": [1.0, 3.0, 1.0]},
        {"scenario": "p", "case": "c", "controller": "ndo-lsmc", "mse": [2.0, 2.0, 1.0]},
    ]
    assert ahead(rows) == [("p", "c", 1), ("p", "c", 2)]


def _learner(**kw) -> RippleLearner:
    return RippleLearner(RippleFfConfig(enabled=True, cycles=(189.0, 189.0, 0.0), **kw), 1e-3)


def test_the_ripple_lms_learns_amplitude_and_phase_of_a_ripple_it_passes_and_cancels_it():
    rl = _learner()
    amp, phase, v = 0.54, 0.7, 0.5  # N m, rad, rad/s: the ripple passes at 189 x 0.5 / 2 pi = 15 Hz
    q = 0.0
    for _ in range(round(3.0 / 1e-3)):
        q_next = q + v * 1e-3
        mid = 0.5 * (q + q_next)
        true = amp * math.sin(189.0 * mid + phase)
        left = true - rl.torque((mid, mid, 0.0))[0]  # what the observer sees: r - r_hat (8m)
        rl.learn((mid, mid, 0.0), (v, 0.01, 0.0), (left, left, 0.0))
        q = q_next
    got = rl.torque((q, q, 0.0))
    assert got[0] == pytest.approx(amp * math.sin(189.0 * q + phase), abs=0.01 * amp)
    assert rl.amplitude()[0] == pytest.approx(amp, rel=0.01)
    assert rl.amplitude()[1] == 0.0  # joint 1 too slow (0.01 rad/s: 0.3 Hz): a steady torque is no ripple
    assert rl.amplitude()[2] == 0.0  # no cycles configured


def test_the_ripple_lms_waits_after_a_reset_and_stays_within_its_bound():
    rl = _learner(max_amplitude=(0.2, 0.2, 0.2))
    for k in range(round(0.5 / 1e-3)):  # WARM_S: the observer converging after an enable
        rl.learn((k * 1e-3, 0.0, 0.0), (1.0, 0.0, 0.0), (50.0, 0.0, 0.0))
    assert rl.amplitude() == (0.0, 0.0, 0.0)
    for k in range(2000):
        q = k * 1e-3
        rl.learn((q, 0.0, 0.0), (1.0, 0.0, 0.0), (50.0 * math.sin(189.0 * q), 0.0, 0.0))
    assert rl.amplitude()[0] == pytest.approx(0.2)  # a huge "ripple" learned only up to max_amplitude


def test_the_ripple_feed_forward_takes_the_platforms_ripple_out_of_the_tracking():
    s = load_setup("platform")
    s = replace(s, scenario=replace(s.scenario, duration=4.0))
    rippled = apply(s, Imperfection("ripple 3 %", "ripple", 0.03))
    rff = RippleFfConfig(enabled=True, cycles=ripple_cycles(s), max_amplitude=(1.8, 1.8, 0.7))
    off = mse_after(simulate(rippled, "ndo-bgftsmc", "sampled"))
    on = mse_after(
        simulate(replace(rippled, controller=replace(s.controller, ripple_ff=rff)), "ndo-bgftsmc", "sampled")
    )
    assert all(a < 0.05 * b for a, b in zip(on, off, strict=True)), (on, off)


def test_the_ripple_feed_forward_needs_the_momentum_observer():
    s = load_setup("paper-sim", "continuous")
    cfg = replace(s.controller, ripple_ff=RippleFfConfig(enabled=True, cycles=(189.0, 189.0, 189.0)))
    with pytest.raises(ValueError, match=r"ripple_ff.*momentum"):
        make_controller(cfg, s.arm, "ndo-bgftsmc")


def test_predicted_replaces_only_the_missing_joints_and_only_within_predict_missing():
    s = load_setup("platform")
    ctrl = make_controller(replace(s.controller, predict_missing=2), s.arm, "ndo-bgftsmc")
    y = ArmState((0.1, 0.2, 0.3), (0.0, 0.0, 0.0))
    ctrl.reset(y)
    assert ctrl.predicted(y, (True, False, True), 1) is None  # no step yet: no prior
    ctrl.step(y, RefSample((0.1, 0.2, 0.3), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    got = ctrl.predicted(y, (True, False, True), 1)
    assert got is not None and got.q[0] == 0.1 and got.q[2] == 0.3
    assert (got.q[1], got.qd[1]) == (ctrl._qprior[1], ctrl._prior[1]) != (0.2, 0.0)
    assert ctrl.predicted(y, (True, False, True), 3) is None  # older than predict_missing: zero torque


def test_late_replies_predicted_track_as_if_none_were_late():
    s = load_setup("platform")
    sc = replace(s.scenario, duration=3.0, late_replies=0.2, seed=3)
    late = replace(s, scenario=sc)
    zero = max(mse_after(simulate(late, "ndo-bgftsmc", "sampled")))
    pred = replace(late, controller=replace(s.controller, predict_missing=3))
    predicted = max(mse_after(simulate(pred, "ndo-bgftsmc", "sampled")))
    on_time = replace(s, scenario=replace(sc, late_replies=0.0))
    nominal = max(mse_after(simulate(on_time, "ndo-bgftsmc", "sampled")))
    assert predicted < 0.01 * zero and predicted < 30.0 * nominal, (zero, predicted, nominal)


def test_the_late_pattern_is_seeded_starts_on_time_and_late_at_its_rate():
    a, b = late_pattern(0.2, 5, 20_000), late_pattern(0.2, 5, 20_000)
    assert a == b and a[0] == (True, True, True) and late_pattern(0.0, 5, 3) == [(True, True, True)] * 3
    share = sum(not f for row in a for f in row) / (3 * len(a))
    assert 0.19 < share < 0.21


def test_the_late_pattern_bounded_in_a_row_is_what_the_daemon_runs_through():
    """The table's late case: never 3 late in a row for one joint (the daemon FAULTs at
    safety.max_missed_replies = 3 in a row), the same draws otherwise (0 keeps the unbounded pattern)."""
    free, bounded = late_pattern(0.2, 5, 20_000), late_pattern(0.2, 5, 20_000, in_row=2)
    longest = [0, 0, 0]
    for j in range(3):
        run = 0
        for row in bounded:
            run = 0 if row[j] else run + 1
            longest[j] = max(longest[j], run)
    assert longest == [2, 2, 2]
    share = sum(not f for row in bounded for f in row) / (3 * len(bounded))
    assert 0.18 < share < 0.2  # the free pattern's 0.2 less the draws that would have made a third
    pairs = [(b, f) for rb, rf in zip(bounded, free, strict=True) for b, f in zip(rb, rf, strict=True)]
    assert all(b == f or (b and not f) for b, f in pairs)  # only late ones made on time


def _rippled_platform(duration: float, rff: bool = True, **ctrl):
    s = load_setup("platform")
    s = apply(replace(s, scenario=replace(s.scenario, duration=duration)), Imperfection("r", "ripple", 0.03))
    c = s.controller
    if rff:
        rff = RippleFfConfig(enabled=True, cycles=ripple_cycles(s), max_amplitude=(1.8, 1.8, 0.7))
        c = replace(c, ripple_ff=rff)
    return replace(s, controller=replace(c, **ctrl))


def test_a_contact_is_still_found_with_the_ripple_feed_forward_learning():
    """Review finding: the learned ripple was in the contact residual, whose noise floor then rose
    above the contact (never found). The residual is D_hat less the friction feed-forward only."""
    contact = ContactConfig(enabled=True, threshold=(0.03, 0.1, 0.02), cycles=3)
    s = _rippled_platform(4.0, contact=contact)
    step = replace(s.scenario, clean_step_torque=(0.0, 1.8, 0.0))  # 10 % of the shoulder's peak at 3 s
    tr = simulate(replace(s, scenario=step), "ndo-bgftsmc", "sampled", variant="clean_step")
    hits = [c for c in tr.contacts if c[0] >= step.clean_step_time and c[1] == 1]
    assert hits and hits[0][0] - step.clean_step_time <= 0.020, tr.contacts[:3]
    assert not [c for c in tr.contacts if c[0] < step.clean_step_time]  # no false one while learning


def test_a_gains_change_keeps_the_learned_ripple_and_the_check_is_the_configs():
    s = _rippled_platform(3.0)
    old = make_controller(s.controller, s.arm, "ndo-bgftsmc")
    old.ripple.a, old.ripple.b = [0.3, 0.2, 0.1], [0.1, -0.2, 0.05]
    new = make_controller(s.controller, s.arm, "ndo-bgftsmc")
    new.carry_from(old)
    assert new.ripple.a == [0.3, 0.2, 0.1] and new.ripple.b == [0.1, -0.2, 0.05]
    d = {"observer": {"kind": "paper"}, "ripple_ff": {"enabled": True, "cycles": [189, 189, 140]}}
    with pytest.raises(ConfigError, match=r"^controller\.ripple_ff\.enabled: .*momentum"):
        parse_controller(d)  # refused as config (a gains request too), never raised in the loop


def test_no_ripple_is_learned_from_an_interval_the_observer_did_not_close():
    """Review finding: after a skipped cycle the LMS took the previous interval's D_bar again."""
    s = _rippled_platform(1.0)
    ctrl = make_controller(s.controller, s.arm, "ndo-bgftsmc")
    y = ArmState((0.1, 0.2, 0.3), (0.5, 0.5, 0.5))
    ref = RefSample((0.1, 0.2, 0.3), (0.5, 0.5, 0.5), (0.0, 0.0, 0.0))
    ctrl.reset(y)
    ctrl.ripple.wait = 0
    ctrl.step(y, ref)
    ctrl.step(ArmState((0.1005, 0.2005, 0.3005), (0.5, 0.5, 0.5)), ref)
    assert ctrl.observer.dbar is not None
    ctrl.skip(ref)
    learned = (list(ctrl.ripple.a), list(ctrl.ripple.b))
    ctrl.step(ArmState((0.1015, 0.2015, 0.3015), (0.5, 0.5, 0.5)), ref)
    assert ctrl.observer.dbar is None and (ctrl.ripple.a, ctrl.ripple.b) == learned


def test_a_non_finite_disturbance_does_not_poison_the_learned_ripple():
    rl = _learner()
    rl.wait = 0
    rl.learn((0.1, 0.1, 0.0), (1.0, 1.0, 0.0), (math.inf, math.nan, 0.0))
    assert rl.amplitude() == (0.0, 0.0, 0.0)
