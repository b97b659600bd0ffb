"""The discrete controller's handling of one-sample-old, quantized replies (docs/controller.md 8f-8j),
unit by unit, with no bus: prediction, quantization cells, the momentum observer, the friction
feed-forward and the contact detector."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import pytest

from ndoarm.config import ConfigError
from ndoarm.control.contact import ContactDetector
from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.control.feedback import friction_model, in_cell, in_cells, innovate, predict
from ndoarm.control.gains import ContactConfig, FrictionFfConfig, parse_controller
from ndoarm.control.model import consts, coriolis_times, terms
from ndoarm.control.momentum import MomentumObserver
from ndoarm.control.plant import rk4_hold

T = 1e-3
Q = (0.3, 0.5, -0.4)
QD = (0.7, -0.4, 0.9)


def _frictionless(arm):
    return replace(arm, viscous=(0.0, 0.0, 0.0), coulomb=(0.0, 0.0, 0.0))


def test_prediction_is_the_nominal_plant_one_period_ahead(paper_arm):
    nominal = _frictionless(paper_arm.scaled(0.98))
    k = consts(nominal)
    t = terms(k, Q[1], Q[2])
    u = (5.0, -12.0, 3.0)
    dhat = (1.5, 2.0, -0.5)  # a disturbance acting as a torque: the plant sees u + dhat
    qp, qdp = predict(t, coriolis_times(t, QD, QD), Q, QD, u, dhat, T)
    x = rk4_hold(nominal, (*Q, *QD), (u[0] + dhat[0], u[1] + dhat[1], u[2] + dhat[2]), T / 10, 10)
    for i in range(3):
        assert qp[i] == pytest.approx(x[i], abs=5e-8)  # O(T^3) rad
        # O(T^2) rad/s: within 1 % of the velocity change it predicts (T qdd, 0.01-0.12 rad/s here)
        assert abs(qdp[i] - x[3 + i]) <= 0.01 * abs(x[3 + i] - QD[i])
    # and it is a real correction: the reply itself is off by about T qd
    assert abs(x[0] - Q[0]) > 5e-4


def test_the_estimate_stays_in_the_cell_the_reply_allows():
    half = (0.01, 0.01, 0.01)
    got = in_cell((1.0, 2.005, -3.1), (1.02, 2.0, -3.0), half)
    assert got == pytest.approx((1.01, 2.005, -3.01))


def test_the_position_the_reply_allows_corrects_the_velocity_prior():
    """8l: where the prior's position left the reply's position cell, the velocity that carried it
    there was off; the velocity prior moves by position_gain / T times the clamp's correction."""
    prior_q, prior_qd = (1.0, 2.0, -3.0), (0.5, -0.2, 0.0)
    q = in_cell(prior_q, (1.0004, 2.0, -3.0), (1e-4, 1e-4, 1e-4))  # joint 1 ended 3e-4 short
    got = innovate(prior_qd, prior_q, q, 0.01 / T)
    assert got == pytest.approx((0.5 + 0.01 * 3e-4 / T, -0.2, 0.0))
    assert innovate(prior_qd, prior_q, prior_q, 0.01 / T) == prior_qd  # inside its cell: no change


def test_a_position_glitch_moves_the_velocity_estimate_no_further_than_its_own_cell():
    """8l corrects the velocity prior by the position, but the velocity reply's cell still bounds it: a
    reply 5 rad off its prior (a glitch) leaves the velocity within its half LSB of the velocity reply."""
    half = (2e-4, 2e-4, 2e-4), (0.01, 0.01, 0.01)
    q, qd = in_cells((5.0, 0.0, 0.0), (0.3, 0.0, 0.0), (0.0, 0.0, 0.0), (0.3, 0.0, 0.0), *half, 10.0)
    assert q[0] == pytest.approx(5.0 - 2e-4)
    assert qd == pytest.approx((0.31, 0.0, 0.0))


def test_a_position_reply_beyond_the_prior_moves_the_velocity_estimate(paper_cfg, paper_arm):
    """The velocity estimate of a controller with position_gain leans towards the position the replies
    show (here a joint 1 running faster than the model says), one without it stays at its prior."""
    lsb = ((4e-4, 4e-4, 4e-4), (0.02, 0.02, 0.02))
    ob = replace(paper_cfg.observer, kind="momentum", velocity_cell=0.5, position_cell=0.5)
    ref = RefSample(Q, QD, (0.0, 0.0, 0.0))

    def velocity_after(gain: float) -> float:
        cfg = replace(paper_cfg, observer=replace(ob, position_gain=gain))
        c = make_controller(cfg, paper_arm, reply_lsb=lsb)
        for k in range(20):  # the replies' position runs ahead of the model by 1e-3 rad per sample
            c.step(ArmState((Q[0] + 1e-3 * k, Q[1], Q[2]), QD), ref)
        return c.last_qd[0]

    plain, leaning = velocity_after(0.0), velocity_after(0.05)
    assert leaning > plain + 0.005, (plain, leaning)


def test_momentum_observer_finds_a_constant_external_torque(paper_arm):
    nominal = _frictionless(paper_arm.scaled(0.98))
    k = consts(nominal)
    obs = MomentumObserver((150.0, 150.0, 150.0), T, second_stage=True)
    d = (4.0, -6.0, 2.5)
    x = (*Q, *QD)
    u = (1.0, 20.0, 8.0)
    tau_in = (u[0] + d[0], u[1] + d[1], u[2] + d[2])
    for _ in range(80):  # 80 ms: two stages at 150 rad/s are within 0.1 % by then
        q, qd = x[0:3], x[3:6]
        t = terms(k, q[1], q[2])
        obs.update(t, coriolis_times(t, qd, qd), qd, u, T)
        x = rk4_hold(nominal, x, tau_in, T / 4, 4)
    assert obs.estimate() == pytest.approx(d, abs=0.02)


def test_one_velocity_lsb_moves_the_momentum_estimate_by_its_inertia_times_bandwidth(paper_arm):
    """The paper's D_NL = lam L M0^-1 moves D_hat by ~lam * LSB on every joint; the momentum form by
    (1 - e^{-wT}) M0 dv / T: the noise scales with the joint's inertia (8f)."""
    k = consts(paper_arm.scaled(0.98))
    t = terms(k, Q[1], Q[2])
    obs = MomentumObserver((150.0, 150.0, 150.0), T, second_stage=False)
    zero = (0.0, 0.0, 0.0)
    obs.update(t, zero, zero, zero, T)
    obs.update(t, zero, zero, (0.0, t.G2, t.G3), T)  # at rest, holding gravity: D_hat stays 0
    assert obs.estimate() == pytest.approx(zero, abs=1e-9)
    dv = 0.0244  # one AK80-9 velocity LSB
    obs.update(t, zero, (dv, 0.0, 0.0), (0.0, t.G2, t.G3), T)
    a = 1.0 - math.exp(-150.0 * T)
    assert obs.estimate()[0] == pytest.approx(a * t.m11 * dv / T, rel=0.02)


def test_friction_feed_forward_is_sent_but_not_learned_by_the_observer(paper_cfg, paper_arm):
    f = FrictionFfConfig(coulomb=(3.0, 2.0, 1.0), viscous=(1.0, 0.5, 0.2), band=0.01)
    cfg = replace(paper_cfg, friction_ff=f, delay_compensation=False)
    with_ff = make_controller(cfg, paper_arm)
    without = make_controller(replace(cfg, friction_ff=FrictionFfConfig()), paper_arm)
    ref = RefSample((0.0, 0.0, 0.0), (0.5, -0.2, 0.0), (0.0, 0.0, 0.0))
    s = ArmState(Q, QD)
    a, b = with_ff.step(s, ref), without.step(s, ref)
    ff = friction_model(f.coulomb, f.viscous, f.band, ref.qd)
    assert a == pytest.approx(tuple(b[i] + ff[i] for i in range(3)))
    assert ff[0] == pytest.approx(3.0 * math.tanh(50.0) + 0.5)
    assert ff[2] == 0.0
    # the observer is fed what the law asked for: the feed-forward is model, not disturbance
    assert with_ff._tau1 == pytest.approx(without._tau1)


def test_predicted_controller_differs_from_the_law_at_the_reply(paper_cfg, paper_arm):
    on = make_controller(paper_cfg, paper_arm)
    off = make_controller(replace(paper_cfg, delay_compensation=False), paper_arm)
    ref = RefSample((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    s = ArmState(Q, QD)
    assert on.predicts and not off.predicts
    assert on.step(s, ref) != pytest.approx(off.step(s, ref))


def test_prior_bandwidth_filters_only_the_d_hat_the_prior_is_made_with(paper_cfg, paper_arm):
    """5.5: the law's state is predicted with D_hat itself either way; only the next reply's prior
    (8h) takes the filtered D_hat, which lags D_hat when it moves (cells off here, so the estimate does
    not depend on the prior and the two controllers' laws must agree)."""
    ob = replace(paper_cfg.observer, kind="momentum", prior_bandwidth=(30.0, 30.0, 30.0))
    slow = make_controller(replace(paper_cfg, observer=ob), paper_arm)
    off = replace(ob, prior_bandwidth=(0.0, 0.0, 0.0))
    plain = make_controller(replace(paper_cfg, observer=off), paper_arm)
    ref = RefSample(Q, QD, (0.0, 0.0, 0.0))
    for k in range(30):
        s = ArmState(Q, (QD[0] + 0.01 * k, QD[1], QD[2]))  # accelerating: D_hat moves
        slow_tau, plain_tau = slow.step(s, ref), plain.step(s, ref)
    assert slow.last_dhat == pytest.approx(plain.last_dhat)  # the same estimate ...
    assert slow_tau == pytest.approx(plain_tau)  # ... and the same law
    assert slow._prior[0] != pytest.approx(plain._prior[0], abs=1e-7)  # a prior made with a lagging D_hat


def _detector(**kw):
    cfg = replace(ContactConfig(enabled=True, threshold=(0.1, 0.1, 0.1), cycles=3, arm_s=0.1), **kw)
    return ContactDetector(cfg, (0.2, 0.2, 0.2), T)


MOVING = (1.0, 1.0, 1.0)


def test_contact_is_reported_after_its_cycles_beyond_the_threshold_and_names_the_joint():
    det = _detector()
    for _ in range(200):  # learn a baseline of 0.5 N m
        assert det.update((0.5, 0.5, 0.5), MOVING, MOVING) is None
    got = [det.update((0.5, 0.5, 0.75), MOVING, MOVING) for _ in range(3)]
    assert got[0] is None and got[1] is None
    assert got[2] is not None and got[2].joint == 2
    assert got[2].residual == pytest.approx(0.25, abs=1e-6)


def test_a_residual_noisier_than_the_threshold_raises_it_instead_of_reporting_contacts():
    det = _detector()
    noise = [(0.06 * (-1) ** k, 0.0, 0.0) for k in range(3000)]  # rms 0.06 N m, beyond 0.1 at times
    assert all(
        det.update((0.5 + n[0] + 0.05 * (k % 3 == 0), 0.5, 0.5), MOVING, MOVING) is None
        for k, n in enumerate(noise)
    )
    got = [det.update((1.5, 0.5, 0.5), MOVING, MOVING) for _ in range(3)]  # 1 N m: a contact
    assert got[2] is not None and got[2].joint == 0 and got[2].threshold > 0.1


def test_the_noise_floor_can_be_turned_off():
    for k, want in ((0.0, True), (5.0, False)):
        det = _detector(noise_k=k)
        for _ in range(1000):
            det.update((0.5, 0.5, 0.5), MOVING, MOVING)
        noisy = [det.update((0.5 + 0.03 * (-1) ** n, 0.5, 0.5), MOVING, MOVING) for n in range(3000)]
        hits = [det.update((0.5 + 0.12 * (-1) ** n, 0.5, 0.5), MOVING, MOVING) for n in range(10)]
        assert not any(noisy) and any(h is not None for h in hits) is want, k


def test_slow_model_error_and_a_stuck_joint_are_not_contacts():
    det = _detector()
    for k in range(3000):  # a 1 N m/s drift of the residual is model error
        assert det.update((0.001 * k, 0.0, 0.0), MOVING, MOVING) is None
    det = _detector()
    for _ in range(200):
        det.update((0.0, 0.0, 0.0), MOVING, MOVING)
    stuck = (0.0, 0.0, 0.0)  # at rest friction is anywhere in +-F_c: a 0.3 N m jump is not a contact
    assert all(det.update((0.3, 0.0, 0.0), stuck, stuck) is None for _ in range(50))


def _converging(x: float, n: int):
    """The residual of an observer started at D_hat = 0 after an enable at rest: it converges to x."""
    return [(x * (1.0 - math.exp(-k / 5.0)), 0.0, 0.0) for k in range(n)]


STUCK = (0.0, 0.0, 0.0)


def test_the_stuck_friction_learned_in_a_long_hold_is_doubted_when_the_joint_breaks_away():
    """Found over the bus: in HOLD the residual holds the stuck friction (anywhere in +-F_c), which the
    baseline learns after FREEZE_S (as it must: the observer converges after an enable, a payload moves
    the model error); the moment the joint broke away the residual fell to the model error while the
    widening was gone within ~0.1 rad/s: a false contact. The threshold now carries that doubt, F_c
    times the envelope of the baseline's step response, until the level has learned it away."""
    det = _detector()
    for _ in range(500):  # moving: the model error is 0
        assert det.update((0.0, 0.0, 0.0), MOVING, MOVING) is None
    for _ in range(1500):  # 1.5 s in HOLD, friction holding 0.15 N m (< F_c = 0.2)
        assert det.update((0.15, 0.0, 0.0), STUCK, STUCK) is None
    assert det.level[0] == pytest.approx(0.15, abs=0.01)  # learned at rest
    got = [det.update((0.0, 0.0, 0.0), MOVING, MOVING) for _ in range(1000)]  # away: the model error
    assert not any(got), next(c for c in got if c)
    assert [det.update((0.25, 0.0, 0.0), MOVING, MOVING) for _ in range(3)][2] is not None  # still seen


def test_an_enable_at_rest_then_moving_off_is_not_a_contact_and_leaves_no_doubt_behind():
    det = _detector(arm_s=0.1)
    for r in _converging(-0.18, 1000):  # HOLD after the enable, friction holding -0.18 N m
        assert det.update(r, STUCK, STUCK) is None
    got = [det.update((0.0, 0.0, 0.0), MOVING, MOVING) for _ in range(3000)]  # away
    assert not any(got), next(c for c in got if c)
    assert det.unsure[0] == 0.0  # learned away: no doubt left beyond the noise floor
    floor = det.cfg.noise_k * math.sqrt(det.var[0])  # (which took in the learning-away, 8j)
    hits = [det.update((0.3, 0.0, 0.0), MOVING, MOVING) for _ in range(3)]
    assert hits[2] is not None and hits[2].threshold == pytest.approx(max(0.1, floor), abs=1e-6), hits


def test_a_push_in_hold_after_an_enable_at_rest_is_judged_against_the_widening_alone():
    """At rest the widening (2 F_c) already covers a stuck friction in the level: the doubt must not add
    to it (0.1 + 2 x 0.2 = 0.5 N m, not 0.7)."""
    det = _detector()
    for r in _converging(0.05, 1500):
        assert det.update(r, STUCK, STUCK) is None
    hits = [det.update((0.65, 0.0, 0.0), STUCK, STUCK) for _ in range(3)]
    assert hits[2] is not None and hits[2].threshold == pytest.approx(0.5, abs=1e-6), hits


def test_no_contact_is_reported_while_the_baseline_is_learned():
    det = _detector(arm_s=0.1)
    assert all(det.update((5.0 * (k % 2), 0.0, 0.0), MOVING, MOVING) is None for k in range(100))


def test_observer_and_contact_config_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"controller\.observer\.kind"):
        parse_controller({"observer": {"kind": "kalman"}})
    with pytest.raises(ConfigError, match=r"controller\.observer\.bandwidth"):
        parse_controller({"observer": {"bandwidth": [100, 0, 100]}})
    with pytest.raises(ConfigError, match=r"controller\.observer\.position_gain"):
        parse_controller({"observer": {"position_gain": -0.1}})
    with pytest.raises(ConfigError, match=r"controller\.observer\.position_gain.*position_cell"):
        parse_controller({"observer": {"position_gain": 0.01, "position_cell": 0}})
    with pytest.raises(ConfigError, match=r"controller\.contact\.cycles"):
        parse_controller({"contact": {"cycles": 0}})
    with pytest.raises(ConfigError, match=r"controller\.contact\.reaction"):
        parse_controller({"contact": {"reaction": "scream"}})
    with pytest.raises(ConfigError, match=r"controller\.friction_ff\.coulomb"):
        parse_controller({"friction_ff": {"coulomb": [-1, 0, 0]}})
    with pytest.raises(ConfigError, match=r"controller\.delay_compensation"):
        parse_controller({"delay_compensation": "yes"})


def test_a_cycle_without_a_fresh_reply_does_not_corrupt_the_estimate(platform_arm):
    """The daemon sends zero torque on a cycle whose replies are not all fresh, without a controller
    step. The next reply is then two periods after the last one the observer saw; closing that interval
    as one period (and with the torque the controller last computed, not the zero that was sent) made
    D_hat jump. ``skip`` starts a new interval instead (its estimate kept) and records the zero torque."""
    from ndoarm.offline.scenario import load_setup

    s = load_setup("platform", "sampled")
    k_arm = _frictionless(platform_arm)  # at rest, friction would change D itself when the arm sags

    def run(gap: bool, use_skip: bool) -> tuple[float, float]:
        ctrl = make_controller(replace(s.controller, friction_ff=FrictionFfConfig()), k_arm)
        ref = RefSample((0.3, 0.5, -0.4), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        x = (0.3, 0.5, -0.4, 0.0, 0.0, 0.0)
        y = ArmState(x[0:3], x[3:6])
        ctrl.reset(y)
        dh = []
        for k in range(400):
            if gap and k == 300:  # this cycle's reply is stale: zero torque, no step
                if use_skip:
                    ctrl.skip(ref)
                tau = (0.0, 0.0, 0.0)
            else:
                tau = ctrl.step(y, ref)
                dh.append(ctrl.last_dhat[1])
            y = ArmState(x[0:3], x[3:6])
            x = rk4_hold(k_arm, x, tau, T / 2, 2)
        late = dh[290:]
        return max(abs(b - a) for a, b in itertools.pairwise(late)), dh[-1]

    smooth, end = run(gap=False, use_skip=False)
    jumped, _ = run(gap=True, use_skip=False)  # what the daemon did: the estimate jumps
    print(f"D_hat step at a stale cycle: {jumped:.4f} N m without skip")
    skipped, end_skip = run(gap=True, use_skip=True)
    print(f"with skip: {skipped:.4f} N m; without a gap: {smooth:.2g}")
    assert jumped > 0.005 and skipped < jumped / 10, (jumped, skipped, smooth)
    assert end_skip == pytest.approx(end, abs=0.005)
