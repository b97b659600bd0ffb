"""The payload estimated on line and put into the model (docs/controller.md 8q, issue 26). Pure, no bus."""

from __future__ import annotations

import math
import random
from dataclasses import replace

import pytest

from ndoarm.config import ConfigError
from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.control.gains import parse_controller
from ndoarm.control.model import consts, coriolis_times, mass_times, terms
from ndoarm.control.options import PayloadConfig
from ndoarm.control.payload import PayloadEstimator, regressor, unit
from ndoarm.offline.imperfections import Imperfection, run_one
from ndoarm.offline.scenario import load_setup


def _torque(arm, q, qd, qdd):
    t = terms(consts(arm), q[1], q[2])
    m, c = mass_times(t, qdd), coriolis_times(t, qd, qd)
    return (m[0] + c[0], m[1] + c[1] + t.G2, m[2] + c[2] + t.G3)


def test_the_regressor_is_the_model_torques_derivative_in_the_payload(platform_arm):
    rng = random.Random(3)
    print("seed 3")
    u = unit(platform_arm)
    for _ in range(20):
        q, qd, qdd = (tuple(rng.uniform(-2, 2) for _ in range(3)) for _ in range(3))
        y = regressor(u, q, qd, qdd)
        a = _torque(replace(platform_arm, payload_mass=0.7), q, qd, qdd)
        b = _torque(replace(platform_arm, payload_mass=0.2), q, qd, qdd)
        for j in range(3):  # linear in the payload: the difference over 0.5 kg is 0.5 Y exactly
            assert (a[j] - b[j]) / 0.5 == pytest.approx(y[j], rel=1e-9, abs=1e-12)


def test_the_estimate_finds_the_missing_payload_and_the_model_takes_it_within_its_bounds(platform_arm):
    rng = random.Random(5)
    print("seed 5")
    cfg = PayloadConfig(estimate=True, max_kg=0.5, apply_s=0.01, max_rate=5.0)
    est = PayloadEstimator(cfg, platform_arm, 1e-3)
    true = 0.3
    for _ in range(3000):
        q, qd, qdd = (tuple(rng.uniform(-1, 1) for _ in range(3)) for _ in range(3))
        y = regressor(est.u, q, qd, qdd)
        dhat = tuple(-(true - est.m) * y[j] + rng.gauss(0.0, 0.01) for j in range(3))
        est.update(q, qd, RefSample(q, qd, qdd), dhat)
    assert est.m == pytest.approx(true, abs=0.01)
    est.reset()
    assert est.delta == 0.0 and est.m == pytest.approx(true, abs=0.01)  # what the model holds stays
    heavy = PayloadEstimator(replace(cfg, max_kg=0.2), platform_arm, 1e-3)
    for _ in range(3000):
        q, qd, qdd = (tuple(rng.uniform(-1, 1) for _ in range(3)) for _ in range(3))
        y = regressor(heavy.u, q, qd, qdd)
        heavy.update(q, qd, RefSample(q, qd, qdd), tuple(-(true - heavy.m) * y[j] for j in range(3)))
    assert heavy.m == 0.2  # never beyond the rating


def test_the_model_takes_a_new_payload_without_a_torque_jump():
    s = load_setup("platform")
    pc = PayloadConfig(estimate=True, max_kg=0.5, apply_s=0.001, max_rate=200.0, min_excitation=1000.0)
    cfg = replace(s.controller, payload=pc)  # (learning nothing itself: min_excitation)
    c = make_controller(cfg, s.arm)
    q, qd = (0.1, 0.5, -0.4), (0.0, 0.0, 0.0)
    ref = RefSample(q, qd, (0.0, 0.0, 0.0))
    c.reset(ArmState(q, qd))
    taus = [c.step(ArmState(q, qd), ref) for _ in range(50)]
    c.payload.delta = 0.2  # as if it had found 0.2 kg missing: the model takes it at the next step
    k0 = c.k
    taus += [c.step(ArmState(q, qd), ref) for _ in range(3)]
    assert c.k != k0 and c.payload.m == pytest.approx(0.2) and c.payload.delta == pytest.approx(0.0)
    jump = max(abs(a - b) for a, b in zip(taus[-1], taus[-4], strict=True))
    g = regressor(c.payload.u, q, qd, (0.0, 0.0, 0.0))
    assert jump < 0.05 * 0.2 * max(abs(x) for x in g)  # the D_hat moved with the model: no jump


@pytest.mark.parametrize("kind", ["momentum", "paper"])
def test_a_model_change_neither_skips_the_observers_next_interval_nor_biases_it(kind):
    """Found on paper-sim with 1 mrad of backlash: each time the model took a new payload the observer
    restarted its interval, and there that set off excursions of up to 12 mrad on the shoulder. The
    observer's last sample is rebased on the new model instead: at rest, holding the new model's
    gravity, the next interval's D_bar is zero (it would be half the gravity's change unrebased)."""
    s = load_setup("platform")
    pc = PayloadConfig(estimate=True, max_kg=0.5, apply_s=0.001, max_rate=200.0, min_excitation=1000.0)
    obs = replace(s.controller.observer, kind=kind)
    c = make_controller(replace(s.controller, payload=pc, observer=obs), s.arm)
    q, qd = (0.1, 0.5, -0.4), (0.0, 0.0, 0.0)
    ref = RefSample(q, qd, (0.0, 0.0, 0.0))
    c.reset(ArmState(q, qd))
    for _ in range(5):
        c.step(ArmState(q, qd), ref)
    c.payload.delta = 0.2
    c.step(ArmState(q, qd), ref)  # the model takes 0.2 kg here
    assert c.payload.m == pytest.approx(0.2)
    t = terms(c.k, q[1], q[2])
    o = c.observer
    if kind == "momentum":
        o.update(t, coriolis_times(t, qd, qd), qd, (0.0, t.G2, t.G3), c.dt)
        assert o.dbar is not None  # the interval was closed
        assert max(abs(x) for x in o.dbar) < 1e-9, o.dbar
    else:  # the paper's observer: its last sample's C0 qd + G0 is the new model's
        assert o.primed and (o.h1, o.h2, o.h3) == pytest.approx((0.0, t.G2, t.G3), abs=1e-12)


def test_with_backlash_the_payload_estimate_costs_the_tracking_nothing():
    """Paper-sim, 1 mrad of play on every joint, its true payload 0: with the payload estimated (8q) as
    well as the play compensated (8p) every joint tracks about as with 8p alone. Within 5x: the play's
    episodes move a joint's MSE by about 3x between runs; before the rebase the shoulder and elbow were
    83x and 36x worse over these 6 s."""
    imp = Imperfection("backlash 1 mrad", "backlash", 1e-3)
    blc = run_one(("paper-sim", imp, "ndo-bgftsmc+blc", 0, 6.0))
    both = run_one(("paper-sim", imp, "ndo-bgftsmc+blc+pay", 0, 6.0))
    print("MSE 8p", blc["mse"], "8p + 8q", both["mse"])
    assert both["stable"] and all(b <= 5.0 * a for a, b in zip(blc["mse"], both["mse"], strict=True))


def test_a_declared_payload_is_in_the_model_and_the_keys_are_checked():
    s = load_setup("platform")
    c = make_controller(replace(s.controller, payload=PayloadConfig(start_kg=0.3, max_kg=0.5)), s.arm)
    assert c.k == consts(replace(s.arm.scaled(s.controller.hbar), payload_mass=0.3))
    assert c.payload is None  # declared, not estimated
    with pytest.raises(ConfigError, match=r"controller\.payload\.start_kg.*above payload\.max_kg"):
        parse_controller({"payload": {"start_kg": 2.0, "max_kg": 1.0}})
    with pytest.raises(ConfigError, match=r"controller\.payload\.forget_s"):
        parse_controller({"payload": {"forget_s": 0}})
    assert parse_controller({}).payload.estimate is False


def test_a_gains_change_keeps_the_estimated_payload():
    s = load_setup("platform")
    cfg = replace(s.controller, payload=PayloadConfig(estimate=True, max_kg=0.5))
    a = make_controller(cfg, s.arm)
    a.payload.m = 0.25
    a.k = consts(a.payload.model())
    b = make_controller(cfg, s.arm)
    b.carry_from(a)
    assert b.payload.m == 0.25 and b.k == a.k


def test_an_unannounced_payload_is_estimated_and_tracked_as_if_declared():
    """The platform with 0.5 kg at the tip the model does not know (the table's worst payload case)."""
    imp = Imperfection("payload 0.5 kg", "payload", 0.5)
    plain = run_one(("platform", imp, "ndo-bgftsmc", 0, 3.0))
    est = run_one(("platform", imp, "ndo-bgftsmc+pay", 0, 3.0))
    lsmc = run_one(("platform", imp, "ndo-lsmc+pay", 0, 3.0))
    print("MSE plain", plain["mse"], "estimated", est["mse"], "NDO-LSMC", lsmc["mse"])
    assert plain["mse"][1] > 1e-6 and est["mse"][1] < plain["mse"][1] / 100.0
    assert est["stable"] and all(a < b for a, b in zip(est["mse"], lsmc["mse"], strict=True))
    assert math.isfinite(est["tv"][1])


# --- found by a hostile review ---------------------------------------------------------------------------


def _moving(rng):
    q = tuple(rng.uniform(-1, 1) for _ in range(3))
    qd = tuple(rng.choice((-1, 1)) * rng.uniform(0.2, 1.0) for _ in range(3))
    return q, qd, tuple(rng.uniform(-1, 1) for _ in range(3))


def test_nothing_is_learned_while_a_contacts_detector_rearms_or_from_a_transient(platform_arm):
    rng = random.Random(11)
    print("seed 11")
    est = PayloadEstimator(PayloadConfig(estimate=True, max_kg=1.0), platform_arm, 1e-3)
    est.reset(1.0, 1e-3)  # a contact reported: the detector re-arms in 1 s
    for _ in range(999):
        q, qd, qdd = _moving(rng)
        est.update(q, qd, RefSample(q, qd, qdd), (0.0, -1.0, -0.5))  # the push goes on
    assert est.delta == 0.0 and est.m == 0.0
    q, qd, qdd = _moving(rng)
    far = RefSample(tuple(x + 0.05 for x in q), qd, qdd)  # 50 mrad off the reference: a transient
    est.wait = 0
    est.update(q, qd, far, (0.0, -1.0, -0.5))
    assert est.delta == 0.0


def test_a_non_finite_sample_never_reaches_the_model(platform_arm):
    rng = random.Random(13)
    print("seed 13")
    est = PayloadEstimator(PayloadConfig(estimate=True, max_kg=1.0, apply_s=0.001), platform_arm, 1e-3)
    est.wait = 0
    q, qd, qdd = _moving(rng)
    est.update(q, qd, RefSample(q, qd, qdd), (0.0, math.nan, 0.0))
    assert est.delta == 0.0 and est.m == 0.0 and math.isfinite(est.p)


def test_the_rate_limit_holds_whatever_apply_s_is(platform_arm):
    for apply_s in (1e-3, 1.5e-3, 0.05):
        est = PayloadEstimator(PayloadConfig(estimate=True, max_kg=5.0, apply_s=apply_s), platform_arm, 1e-3)
        est.wait = 10**9  # learning nothing: only the applications of a large estimate
        est.delta = 4.0
        q, qd, qdd = (0.0, 0.3, 0.3), (0.5, 0.5, 0.5), (0.0, 0.0, 0.0)
        for _ in range(1000):
            est.update(q, qd, RefSample(q, qd, qdd), (0.0, 0.0, 0.0))
        assert est.m == pytest.approx(1.0, abs=0.06)  # max_rate 1 kg/s over 1 s
    with pytest.raises(ConfigError, match=r"controller\.payload\.apply_s: shorter than a cycle"):
        parse_controller({"payload": {"apply_s": 1e-4}})


def test_an_enable_restarts_the_estimate_keeps_the_model_and_the_status_shows_it():
    from ndoarm.control.payload import payload_summary

    s = load_setup("platform")
    c = make_controller(replace(s.controller, payload=PayloadConfig(estimate=True, max_kg=0.5)), s.arm)
    c.payload.m, c.payload.delta, c.payload.wait = 0.3, 0.2, 0
    c.reset(ArmState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert c.payload.delta == 0.0 and c.payload.wait > 0 and c.payload.m == 0.3
    assert payload_summary(c) == {"model_kg": 0.3, "estimating": True}
    d = make_controller(replace(s.controller, payload=PayloadConfig(start_kg=0.2, max_kg=0.5)), s.arm)
    assert payload_summary(d) == {"model_kg": 0.2, "estimating": False}
