"""The Coulomb adaptation at reversals (docs/controller.md 8k): pure, no bus."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import pytest

from ndoarm.config import ConfigError, load_yaml
from ndoarm.control.adapt import ADAPT_MAX, Adaptation, CoulombAdapter, take_adaptation
from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.control.gains import FrictionFfConfig, parse_controller
from ndoarm.control.params import parse_arm

from .conftest import CONFIGS

T = 1e-3
FF = FrictionFfConfig(coulomb=(1.2, 1.2, 1.2), viscous=(0.0, 0.0, 0.0), adapt=1.0)


def _sweep(adapter, v_of, dprime_of, qd_of=None, n=600):
    """Feed a reference velocity v(t) through a reversal; D'(v) and the joint's velocity as given."""
    out = []
    for k in range(n):
        v = v_of(k * T)
        qd = v if qd_of is None else qd_of(k * T)
        out += adapter.update((v, 0.2, 0.2), (qd, 0.2, 0.2), (dprime_of(v), 0.0, 0.0))
    return out


def _reversing(t):
    return 0.2 - t  # through zero at t = 0.2 s, qdd = -1 rad/s^2


def test_a_reversal_finds_the_coulomb_mismatch_and_an_external_torque_cancels():
    a = CoulombAdapter(FF, T)
    true_fc, external = 1.0, 0.7  # D' = F_hat - F + tau_ext, the Coulomb parts flipping together
    got = _sweep(a, _reversing, lambda v: external + (1.2 - true_fc) * math.copysign(1.0, v))
    assert len(got) == 1 and got[0].joint == 0
    assert got[0].jump == pytest.approx(-0.4)
    assert a.coulomb[0] == pytest.approx(true_fc) and a.coulomb[1:] == [1.2, 1.2]
    assert a.count == 1


def test_no_reversal_no_joint_motion_and_bounds():
    a = CoulombAdapter(FF, T)
    assert _sweep(a, lambda t: 0.2 - t if t < 0.18 else 0.02 + (t - 0.18), lambda v: 5.0 * (v < 0.1)) == []
    held = _sweep(a, _reversing, lambda v: -3.0 * math.copysign(1.0, v), qd_of=lambda t: 0.0)
    assert held == []  # the reference reversed, the joint did not (held, blocked): nothing learned
    big = _sweep(a, _reversing, lambda v: -3.0 * math.copysign(1.0, v))
    assert big[0].new == pytest.approx(ADAPT_MAX * 1.2)  # a 3 N m "mismatch" is clamped


def test_the_adaptation_is_bumpless():
    """The observer's D' and the torque history move with the feed-forward: the torques that follow are
    those the controller would have sent without the change (tau = law - D' + F_hat)."""
    d = load_yaml(CONFIGS / "platform.yaml")
    ctl = make_controller(parse_controller(d["controller"]), parse_arm(d["arm"]))
    assert ctl.adapter is not None
    s = ArmState((0.1, 0.2, 0.3), (0.3, 0.3, 0.3))
    ref = RefSample((0.1, 0.2, 0.3), (0.3, 0.3, 0.3), (0.0, 0.0, 0.0))
    for _ in range(20):
        ctl.step(s, ref)
    moved = copy.deepcopy(ctl)
    moved.adapter.coulomb[1] = 0.15
    take_adaptation(moved, Adaptation(1, 0.1, 0.2, 0.15), ref.qd[1])
    assert moved.ff.coulomb == pytest.approx((0.2, 0.15, 0.1))
    for _ in range(5):
        assert moved.step(s, ref) == pytest.approx(ctl.step(s, ref), abs=1e-12)


def test_adapt_is_a_share_in_0_1_and_named_when_wrong():
    with pytest.raises(ConfigError, match=r"friction_ff\.adapt"):
        parse_controller({"name": "ndo-bgftsmc", "friction_ff": {"coulomb": 1.0, "adapt": 1.5}})
    assert replace(FF, adapt=0.0).adapt == 0.0
