"""Controller tests. The reference torques are computed here from docs/controller.md's equations with
numpy, with M, C and G written out again from section 2.1, not taken from the project's code."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ndoarm.control import ArmState, RefSample, make_controller
from ndoarm.control.controllers import CONTROLLERS
from ndoarm.control.gains import FrictionFfConfig

Q = np.array([0.3, 0.7, -0.4])
QD = np.array([0.5, -0.8, 1.1])
QDES = np.array([0.25, 0.72, -0.3])
QDDES = np.array([0.4, -0.6, 1.0])
QDDDES = np.array([-0.3, 0.2, 0.5])
DHAT = np.array([3.0, -2.0, 1.5])


def doc_model(arm, hbar, q, qd):
    """M0, C0, G0 of section 2.1, scaled by hbar (eq. 2)."""
    _, m2, m3 = arm.link_masses
    _, l2, l3 = arm.link_lengths
    I1 = arm.yaw_inertia + arm.rotor_inertia[0]
    a = (m2 / 3 + m3) * l2**2
    b = m3 * l2 * l3
    c = m3 * l3**2 / 3
    c2, c3, c23, s3 = math.cos(q[1]), math.cos(q[2]), math.cos(q[1] + q[2]), math.sin(q[2])
    M = np.array(
        [
            [I1 + a * c2**2 + b * c2 * c23 + c * c23**2, 0, 0],
            [0, a + c + b * c3 + arm.rotor_inertia[1], c + b / 2 * c3],
            [0, c + b / 2 * c3, c + arm.rotor_inertia[2]],
        ]
    )
    d2 = -a * math.sin(2 * q[1]) - b * math.sin(2 * q[1] + q[2]) - c * math.sin(2 * q[1] + 2 * q[2])
    d3 = -b * c2 * math.sin(q[1] + q[2]) - c * math.sin(2 * q[1] + 2 * q[2])
    C = np.array(
        [
            [0.5 * (d2 * qd[1] + d3 * qd[2]), 0.5 * d2 * qd[0], 0.5 * d3 * qd[0]],
            [-0.5 * d2 * qd[0], -b / 2 * s3 * qd[2], -b / 2 * s3 * (qd[1] + qd[2])],
            [-0.5 * d3 * qd[0], b / 2 * s3 * qd[1], 0],
        ]
    )
    g = arm.gravity
    G = np.array([0, g * ((m2 / 2 + m3) * l2 * c2 + m3 * l3 / 2 * c23), g * m3 * l3 / 2 * c23])
    return hbar * M, hbar * C, hbar * G


def impfal(s, b, c, d, f1, f2):
    a = np.abs(s)
    return np.where(
        a <= c,
        f1 * s / c ** (1 - b),
        np.where(a <= d, f1 * a**b * np.sign(s), (f1 * d**b + f2 * (a - d)) * np.sign(s)),
    )


def reaching(cfg, s, phi):
    r = cfg.reaching
    return -r.mu1 * np.array(r.k1) * s - np.array(r.k2) * (r.mu1 + r.mu2 * np.abs(s) ** r.z) * phi


def expected(name, cfg, arm, dhat):
    M0, C0, G0 = doc_model(arm, cfg.hbar, Q, QD)
    e = Q - QDES
    ed = QD - QDDES
    if name in ("ndo-bgftsmc", "bgftsmc"):
        g = cfg.gftsm
        al, be, r = np.array(g.alpha), np.array(g.beta), g.o / g.p
        qd_r = QDDES - al * e - be * np.abs(e) ** r * np.sign(e)  # eq. 18 (consistent variant)
        s = ed + al * e + be * np.abs(e) ** r * np.sign(e)  # eq. 21
        qdd_r = QDDDES - al * ed - be * r * np.maximum(np.abs(e), g.eps) ** (r - 1) * ed  # eq. 22
        tau_eq = M0 @ qdd_r + C0 @ qd_r + G0 - e - (dhat if name == "ndo-bgftsmc" else 0)  # eq. 25
        i = cfg.impfal
        return tau_eq + reaching(cfg, s, impfal(s, i.b, i.c, i.d, i.f1, i.f2))  # eqs. 29, 30
    if name == "ndo-lsmc":
        lam = np.array(cfg.lsmc.lam)
        s = ed + lam * e
        return M0 @ (QDDDES - lam * ed) + C0 @ QD + G0 - dhat + reaching(cfg, s, np.sign(s))
    if name == "ndo-nftsmc":
        n = cfg.nftsmc
        pq = n.p / n.q
        s = e + n.alpha * np.abs(e) ** n.gamma * np.sign(e) + n.beta * np.abs(ed) ** pq * np.sign(ed)
        acc = QDDDES - n.q / (n.beta * n.p) * np.abs(ed) ** (2 - pq) * np.sign(ed) * (
            1 + n.alpha * n.gamma * np.abs(e) ** (n.gamma - 1)
        )
        return M0 @ acc + C0 @ QD + G0 - dhat + reaching(cfg, s, np.sign(s))
    if name == "ctpd":
        kp, kd = np.array(cfg.ctpd.kp), np.array(cfg.ctpd.kd)
        return M0 @ (QDDDES - kd * ed - kp * e) + C0 @ QD + G0
    raise AssertionError(name)


STATE = ArmState(tuple(Q), tuple(QD))
REF = RefSample(tuple(QDES), tuple(QDDES), tuple(QDDDES))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_law_matches_hand_computed_torque(name, paper_cfg, paper_arm, platform_arm):
    for arm in (paper_arm, platform_arm):
        ctrl = make_controller(paper_cfg, arm, name)
        got = np.array(ctrl.law(STATE, REF, tuple(DHAT)))
        uses_dhat = ctrl.observer is not None
        want = expected(name, paper_cfg, arm, DHAT if uses_dhat else np.zeros(3))
        assert np.allclose(got, want, rtol=1e-12, atol=1e-9), (name, got, want)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_first_step_is_the_law_with_zero_estimate(name, paper_cfg, paper_arm):
    # the law at the reply itself, without the feed-forward (8g and 8i have tests of their own)
    paper_cfg = replace(paper_cfg, delay_compensation=False, friction_ff=FrictionFfConfig())
    ctrl = make_controller(paper_cfg, paper_arm, name)
    ctrl.reset(STATE)
    got = np.array(ctrl.step(STATE, REF))
    assert np.allclose(got, expected(name, paper_cfg, paper_arm, np.zeros(3)), rtol=1e-12, atol=1e-9)


def test_controllers_are_chosen_by_name(paper_cfg, paper_arm):
    for name in CONTROLLERS:
        assert make_controller(paper_cfg, paper_arm, name).name == name
    assert make_controller(replace(paper_cfg, name="ndo-lsmc"), paper_arm).name == "ndo-lsmc"
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        make_controller(paper_cfg, paper_arm, "pid")


@pytest.mark.parametrize("name", ["ndo-bgftsmc", "bgftsmc", "ndo-nftsmc"])
def test_torque_finite_as_error_vanishes_with_nonzero_rate(name, paper_cfg, paper_arm):
    ctrl = make_controller(paper_cfg, paper_arm, name)
    ref_q = np.array([0.2, 0.4, -0.1])
    prev = None
    for ex in (1e-2, 1e-4, 1e-8, 1e-12, 1e-300, 0.0, -1e-300, -1e-12):
        state = ArmState(tuple(ref_q + ex), (0.7, -0.5, 0.3))
        tau = np.array(ctrl.law(state, RefSample(tuple(ref_q), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), (0, 0, 0)))
        assert np.isfinite(tau).all() and np.abs(tau).max() < 1e4, (ex, tau)
        if prev is not None and abs(ex) < 1e-8:
            assert np.abs(tau - prev).max() < 1.0  # no jump at e = 0
        prev = tau


def test_saturation_is_applied_and_fed_to_the_observer(paper_cfg, paper_arm):
    cfg = replace(
        paper_cfg, torque_limit=(1.0, 2.0, 3.0), observer=replace(paper_cfg.observer, feedback_delay=0)
    )
    ctrl = make_controller(cfg, paper_arm, "ndo-bgftsmc")
    ctrl.reset(STATE)
    tau = ctrl.step(STATE, REF)
    assert all(abs(t) <= lim for t, lim in zip(tau, (1.0, 2.0, 3.0), strict=True))
    assert any(abs(t) == lim for t, lim in zip(tau, (1.0, 2.0, 3.0), strict=True))


def test_reset_forgets_the_estimate(paper_cfg, paper_arm):
    ctrl = make_controller(paper_cfg, paper_arm, "ndo-bgftsmc")
    ctrl.reset(STATE)
    for i in range(5):
        ctrl.step(ArmState(tuple(Q), tuple(QD * (1 + 0.1 * i))), REF)
    assert np.abs(ctrl.observer.estimate(tuple(QD))).max() > 0
    ctrl.reset(STATE)
    assert ctrl.observer.estimate(tuple(QD)) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
