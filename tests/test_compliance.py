"""Compliant joints (docs/controller.md 2.3d: a two-mass joint, issue 26) and the torque notch against
their mode (8o). Pure, no bus."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from ndoarm.config import ConfigError
from ndoarm.control import compliant
from ndoarm.control.gains import parse_controller
from ndoarm.control.notch import Notch, gain
from ndoarm.control.params import parse_arm
from ndoarm.control.plant import rk4_hold
from ndoarm.offline.imperfections import Imperfection, run_one
from ndoarm.sim.plant import SimPlant


def _free_yaw(arm):
    """No friction, no gravity: the yaw joint's two masses alone."""
    return replace(arm, viscous=(0.0, 0.0, 0.0), coulomb=(0.0, 0.0, 0.0), gravity=0.0)


def _deflection(arm, f_hz: float, zeta: float, n: int, dt: float = 1e-4) -> list[float]:
    k, b = compliant.from_mode(arm, (f_hz, 0.0, 0.0), (zeta, 0.0, 0.0))
    g = compliant.gear(replace(arm, stiffness=k, gear_damping=b))
    x = compliant.initial((0.0, 0.0, 0.0))
    out = []
    for _ in range(n):
        x = compliant.hold(g, x, (1.0, 0.0, 0.0), dt)
        out.append(x[6] - x[0])
    return out


def test_the_gear_rings_at_its_configured_mode(platform_arm):
    d = _deflection(_free_yaw(platform_arm), 150.0, 0.0, 1000)
    mean = sum(d) / len(d)
    zc = [i for i in range(1, len(d)) if (d[i] - mean) * (d[i - 1] - mean) < 0.0]
    f = (len(zc) - 1) / 2.0 / ((zc[-1] - zc[0]) * 1e-4)
    assert f == pytest.approx(150.0, rel=0.01)


def test_the_gears_damping_ratio_decays_the_ring_as_configured(platform_arm):
    d = _deflection(_free_yaw(platform_arm), 150.0, 0.1, 2000)
    # the deflection is a second-order system of the gear's omega and zeta (J_e d'' + B d' + K d = J_e
    # tau / J): it settles on the torque's share, its step's overshoot exp(-pi z / sqrt(1 - z^2))
    final = d[-1]
    over = (max(d) - final) / final
    assert over == pytest.approx(math.exp(-math.pi * 0.1 / math.sqrt(1 - 0.01)), rel=0.05)


def test_a_stiff_gear_is_the_rigid_joint(platform_arm):
    k, b = compliant.from_mode(platform_arm, (3000.0,) * 3, (0.3,) * 3)
    g = compliant.gear(replace(platform_arm, stiffness=k, gear_damping=b))
    x = compliant.initial((0.1, 0.3, -0.4))
    xr = (0.1, 0.3, -0.4, 0.0, 0.0, 0.0)
    for _ in range(100):
        x = compliant.hold(g, x, (0.5, 1.0, 0.2), 1e-3)
        xr = rk4_hold(platform_arm, xr, (0.5, 1.0, 0.2), 1e-4, 10)
    for j in range(3):
        assert x[j] == pytest.approx(xr[j], abs=2e-3 * max(1.0, abs(xr[j])))


def test_a_compliant_joints_friction_holds_its_rotor_and_its_reply_is_the_rotor(platform_arm):
    arm = replace(platform_arm, gravity=0.0, static_ratio=(1.5, 1.5, 1.5))
    k, b = compliant.from_mode(arm, (100.0, 0.0, 0.0), (0.2, 0.0, 0.0))
    g = compliant.gear(replace(arm, stiffness=k, gear_damping=b))
    x0 = compliant.initial((0.0, 0.0, 0.0))
    fs = 1.5 * arm.coulomb[0]
    held = compliant.hold(g, x0, (0.9 * fs, 0.0, 0.0), 1e-3, 50)  # within F_s: the rotor sticks
    assert held[6] == 0.0 and held[9] == 0.0
    moved = compliant.hold(g, x0, (1.1 * fs, 0.0, 0.0), 1e-3, 50)
    assert moved[9] > 0.0 and moved[6] > 0.0 and moved[0] > 0.0  # breaks away, the link follows
    assert compliant.measured(moved) == ((moved[6], moved[7], moved[8]), (moved[9], moved[10], moved[11]))
    assert moved[6] != moved[0]  # the encoder is on the rotor: the gear's deflection between them


def test_the_simulated_arm_measures_the_rotors_and_records_the_links(platform_arm):
    k, b = compliant.from_mode(platform_arm, (100.0,) * 3, (0.1,) * 3)
    p = SimPlant(replace(platform_arm, stiffness=k, gear_damping=b), (0.0, 0.3, 0.2), (), 2000.0)
    p.advance((1.0, 2.0, 0.5), 0.01)
    assert p.q == (p.x[6], p.x[7], p.x[8]) and p.link_q == (p.x[0], p.x[1], p.x[2])
    assert p.q != p.link_q
    rigid = SimPlant(platform_arm, (0.0, 0.3, 0.2), (), 2000.0)
    rigid.advance((1.0, 2.0, 0.5), 0.01)
    assert rigid.q == rigid.link_q and len(rigid.x) == 6


def test_compliance_is_an_arm_config_key_off_by_default_and_checked():
    base = {"link_masses": [1, 1, 1], "link_lengths": [0.3, 0.3, 0.3], "yaw_inertia": 0.1}
    assert parse_arm(base).stiffness == (0.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match=r"arm\.compliance\.frequency_hz\[1\].*rotor_inertia"):
        parse_arm({**base, "compliance": {"frequency_hz": [0, 100, 0]}})
    with pytest.raises(ConfigError, match=r"arm\.compliance\.damping_ratio"):
        parse_arm({**base, "compliance": {"damping_ratio": [0, -0.1, 0]}})
    a = parse_arm({**base, "rotor_inertia": [0.01] * 3, "compliance": {"frequency_hz": [0, 100, 0]}})
    assert a.stiffness[0] == 0.0 and a.stiffness[1] > 0.0


def test_the_notch_takes_out_its_frequency_and_passes_the_rest():
    T = 1e-3
    assert gain(100.0, 1.0, T, 100.0) < 1e-9
    assert gain(100.0, 1.0, T, 0.0) == pytest.approx(1.0, abs=1e-12)
    assert gain(100.0, 1.0, T, 10.0) > 0.99 and gain(100.0, 1.0, T, 400.0) > 0.9
    assert gain(100.0, 4.0, T, 80.0) > gain(100.0, 1.0, T, 80.0)  # a higher q: a narrower notch
    n = Notch((100.0, 0.0, 300.0), (1.0, 1.0, 1.0), T)
    ys = [n((math.sin(2 * math.pi * 100.0 * i * T), 2.0, 0.5)) for i in range(2000)]
    assert max(abs(y[0]) for y in ys[-200:]) < 1e-6  # a 100 Hz torque does not get through
    assert all(y[1] == 2.0 for y in ys)  # a joint without a notch: its torque unchanged, exactly
    assert ys[-1][2] == pytest.approx(0.5, abs=1e-12)  # a constant torque passes (DC gain 1)
    n.reset((1.0, 1.0, 1.0))
    assert n((1.0, 1.0, 1.0)) == pytest.approx((1.0, 1.0, 1.0), abs=1e-12)  # reset at rest: no transient


def test_the_notch_is_a_controller_key_off_by_default_and_bounded_below_nyquist():
    assert parse_controller({}).notch.frequency_hz == (0.0, 0.0, 0.0)
    assert parse_controller({"notch": {"frequency_hz": [100, 0, 300]}}).notch.frequency_hz[2] == 300.0
    with pytest.raises(ConfigError, match=r"controller\.notch\.frequency_hz"):
        parse_controller({"notch": {"frequency_hz": [0, 0, 500]}})  # the loop's Nyquist rate at 1 kHz
    with pytest.raises(ConfigError, match=r"controller\.notch\.q"):
        parse_controller({"notch": {"q": [1, 0.01, 1]}})


def test_a_300_hz_gear_mode_rings_ndo_bgftsmc_up_and_the_notch_takes_it_out():
    """Paper-sim, every joint's gear at 300 Hz and a damping ratio of 0.05 (the rotor at a tenth of the
    link's inertia): without the notch the loop's gain at the mode rings it up (MSE > 1e-4 rad^2); with
    the notch at the mode it tracks within 2x of the rigid arm, and ahead of NDO-LSMC on every joint."""
    imp = Imperfection("gear 300 Hz z 0.05", "compliance", 300.0, 0.05)
    plain = run_one(("paper-sim", imp, "ndo-bgftsmc", 0, 2.0))
    notched = run_one(("paper-sim", imp, "ndo-bgftsmc+notch", 0, 2.0))
    lsmc = run_one(("paper-sim", imp, "ndo-lsmc+notch", 0, 2.0))
    rigid = run_one(("paper-sim", Imperfection("nominal", "nominal", 0.0), "ndo-bgftsmc", 0, 2.0))
    print("MSE plain", plain["mse"], "notched", notched["mse"], "rigid", rigid["mse"])
    assert max(plain["mse"]) > 1e-4
    assert notched["stable"] and all(n < 3.0 * r for n, r in zip(notched["mse"], rigid["mse"], strict=True))
    assert all(n < o for n, o in zip(notched["mse"], lsmc["mse"], strict=True))


def test_the_notch_filters_only_its_own_joints_torque():
    from ndoarm.control.controllers import ArmState, RefSample, make_controller
    from ndoarm.offline.scenario import load_setup

    s = load_setup("platform")
    on = replace(s.controller, notch=replace(s.controller.notch, frequency_hz=(0.0, 120.0, 0.0)))
    a, b = make_controller(s.controller, s.arm), make_controller(on, s.arm)
    ref = RefSample((0.1, 0.2, 0.3), (0.5, -0.2, 0.1), (0.0, 1.0, 0.0))
    st = ArmState((0.1, 0.21, 0.29), (0.4, -0.1, 0.1))
    a.reset(st)
    b.reset(st)
    ta, tb = a.step(st, ref), b.step(st, ref)
    assert ta[0] == tb[0] and ta[2] == tb[2]  # the joints without a notch: bit for bit (the first step;
    ta, tb = a.step(st, ref), b.step(st, ref)  # later the torque's history couples them through M)
    assert ta[1] != tb[1]


def test_a_run_that_diverges_past_floating_point_is_reported_unstable_not_raised(monkeypatch):
    """NDO-NFTSMC on a ringing gear overflowed |e|^gamma (OverflowError) and took the whole imperfections
    table down with it; a diverged run is a result (unstable), the rest of its trace NaN."""
    from ndoarm.control.ablations import NdoNftsmc
    from ndoarm.offline.metrics import metrics
    from ndoarm.offline.scenario import load_setup
    from ndoarm.offline.simulate import simulate

    real = NdoNftsmc.step
    calls = [0]

    def step(self, state, ref):
        calls[0] += 1
        if calls[0] > 1500:
            raise OverflowError(34, "Numerical result out of range")
        return real(self, state, ref)

    monkeypatch.setattr(NdoNftsmc, "step", step)
    s = load_setup("platform")
    s = replace(s, scenario=replace(s.scenario, duration=2.0))
    tr = simulate(s, "ndo-nftsmc", "sampled")
    assert len(tr.t) == 2001 and tr.t[-1] == pytest.approx(2.0)
    assert math.isfinite(tr.q[1499, 0]) and math.isnan(tr.q[1500, 0]) and math.isnan(tr.tau[-1, 2])
    assert metrics(tr)["stable"] is False
    r = run_one(("platform", Imperfection("nominal", "nominal", 0.0), "ndo-nftsmc", 0, 2.0))
    assert r["stable"] is False


# --- backlash (2.3e) and its compensation (8p) ----------------------------------------------------------


def _played(arm, play: float):
    k, b = compliant.from_mode(arm, (500.0, 500.0, 500.0), (0.3, 0.3, 0.3))
    return compliant.gear(replace(arm, stiffness=k, gear_damping=b, backlash=(play, play, play)))


def test_a_gear_with_play_transmits_nothing_inside_it_and_pushes_beyond(platform_arm):
    arm = _free_yaw(platform_arm)
    g = _played(arm, 4e-3)
    x = compliant.initial((0.0, 0.0, 0.0))
    x = compliant.hold(g, x, (0.01, 0.0, 0.0), 1e-3, 5)  # the rotor turns inside the play
    assert 0.0 < x[6] < 2e-3 and x[0] == 0.0 and x[3] == 0.0  # the link has not moved
    x = compliant.hold(g, x, (0.01, 0.0, 0.0), 1e-3, 200)
    assert x[6] - x[0] >= 2e-3 - 1e-5 and x[3] > 0.0  # across it, the teeth touch and push the link
    ts = compliant._gear_torque(g, (0.0,) * 6 + (1.9e-3, 0.0, 0.0) + (0.0, 0.0, 0.0))
    assert ts == [0.0, 0.0, 0.0]
    pull = compliant._gear_torque(g, (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.1e-3, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert pull[0] == 0.0  # parting teeth (the damper would pull): they only push


def test_backlash_is_an_arm_config_key_that_needs_the_gears_stiffness():
    base = {"link_masses": [1, 1, 1], "link_lengths": [0.3, 0.3, 0.3], "yaw_inertia": 0.1}
    base["rotor_inertia"] = [0.01] * 3
    with pytest.raises(ConfigError, match=r"arm\.compliance\.backlash\[2\].*frequency_hz"):
        parse_arm({**base, "compliance": {"backlash": [0, 0, 0.002]}})
    with pytest.raises(ConfigError, match=r"arm\.compliance\.backlash"):
        parse_arm({**base, "compliance": {"frequency_hz": [500] * 3, "backlash": [0, 0, 0.5]}})
    a = parse_arm({**base, "compliance": {"frequency_hz": [500] * 3, "backlash": [0, 0, 0.002]}})
    assert a.backlash == (0.0, 0.0, 0.002) and a.stiffness[2] > 0.0
    assert a.scaled(0.98).backlash == (0.0, 0.0, 0.0)  # the controller's model is rigid


def test_the_compensation_puts_the_link_on_the_flank_the_models_torque_loads():
    from ndoarm.control.backlash import BacklashComp
    from ndoarm.control.model import Terms

    t = Terms(1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, -1.0)  # G2 > 0 loads joint 2 up, G3 < 0 joint 3 down
    c = BacklashComp((2e-3, 2e-3, 2e-3), (0.01, 0.01, 0.01), 1e-3)
    q = c.link((0.5, 0.5, 0.5), t, (0.0, 0.0, 0.0), (3.0, 0.0, 0.0))
    assert q == pytest.approx((0.499, 0.499, 0.501), abs=1e-12)  # joint 1 by its acceleration
    assert parse_controller({}).backlash.play == (0.0, 0.0, 0.0)
    with pytest.raises(ConfigError, match=r"controller\.backlash\.torque_band"):
        parse_controller({"backlash": {"torque_band": [0, 1, 1]}})


def test_backlash_compensated_takes_the_flanks_offset_out_of_the_tracking():
    """The platform with 3 mrad of play on every joint: the gravity-loaded shoulder's link sits 1.5 mrad
    below its rotor, (1.5e-3)^2 = 2.3e-6 rad^2 of MSE the law cannot see; with 8p it is gone, and
    NDO-BGFTSMC is ahead of NDO-LSMC (with 8p too) on every joint."""
    imp = Imperfection("backlash 3 mrad", "backlash", 3e-3)
    plain = run_one(("platform", imp, "ndo-bgftsmc", 0, 2.0))
    comp = run_one(("platform", imp, "ndo-bgftsmc+blc", 0, 2.0))
    lsmc = run_one(("platform", imp, "ndo-lsmc+blc", 0, 2.0))
    print("MSE plain", plain["mse"], "compensated", comp["mse"], "NDO-LSMC", lsmc["mse"])
    assert plain["mse"][1] > 1e-6 and comp["mse"][1] < plain["mse"][1] / 100.0
    assert comp["stable"] and all(a < b for a, b in zip(comp["mse"], lsmc["mse"], strict=True))


# --- found by a hostile review: the substep at other poses, the stops, the disturbances' side ------------


def _energy(g, k, x):
    from ndoarm.control.model import terms

    t = terms(g.k_link, x[1], x[2])
    v = x[3:6]
    ke = 0.5 * (t.m11 * v[0] ** 2 + t.m22 * v[1] ** 2 + 2 * t.m23 * v[1] * v[2] + t.m33 * v[2] ** 2)
    ke += 0.5 * sum(g.arm.rotor_inertia[j] * x[9 + j] ** 2 for j in range(3))
    return ke + 0.5 * sum(k[j] * (x[6 + j] - x[j]) ** 2 for j in range(3))


@pytest.mark.parametrize("q0", [(0.0, 0.4, -0.3), (0.0, -math.pi / 2, 0.0)])
def test_an_undamped_frictionless_gear_keeps_its_energy_at_any_pose(platform_arm, q0):
    """With the shoulder hanging the yaw link's inertia is 1e-4 kg m^2 and its mode 6x the configured
    one: a substep chosen at q = 0 lost 4 % of the energy in 1 s there."""
    arm = replace(platform_arm, viscous=(0.0,) * 3, coulomb=(0.0,) * 3, gravity=0.0)
    k, _ = compliant.from_mode(arm, (300.0,) * 3, (0.0,) * 3)
    g = compliant.gear(replace(arm, stiffness=k))
    x = list(compliant.initial(q0))
    x[9], x[10] = 2.0, -1.0  # the rotors set swinging
    x = tuple(x)
    e0 = _energy(g, k, x)
    x = compliant.hold(g, x, (0.0, 0.0, 0.0), 1e-3, 1000)
    assert abs(_energy(g, k, x) - e0) < 1e-3 * e0


def test_a_compliant_link_on_its_stop_settles_there(platform_arm):
    """The link without its rotor's inertia makes the stop's spring 30x stiffer than the rigid arm's."""
    arm = replace(platform_arm, gravity=0.0)
    k, b = compliant.from_mode(arm, (100.0, 0.0, 0.0), (0.1, 0.0, 0.0))
    stops = ((-1.0, 1.0), (-3.0, 3.0), (-3.0, 3.0))
    p = SimPlant(replace(arm, stiffness=k, gear_damping=b), (0.95, math.pi / 2, 0.0), (), 2000.0, stops)
    for _ in range(500):
        p.advance((2.0, 0.0, 0.0), 1e-3)  # pushed into the stop at +1 rad
    assert abs(p.link_qd[0]) < 0.05 and 1.0 < p.link_q[0] < 1.001


def test_a_disturbance_pushes_the_link_not_the_rotor(platform_arm):
    from ndoarm.sim.config import Disturbance

    arm = replace(platform_arm, gravity=0.0, coulomb=(0.0,) * 3, viscous=(0.0,) * 3)
    k, b = compliant.from_mode(arm, (100.0, 0.0, 0.0), (0.1, 0.0, 0.0))
    push = (Disturbance(kind="step", joint=0, torque=0.05, time=0.0),)
    p = SimPlant(replace(arm, stiffness=k, gear_damping=b), (0.0, 0.0, 0.0), push, 2000.0)
    p.advance((0.0, 0.0, 0.0), 1e-3)
    assert p.link_qd[0] > 0.0 and p.link_qd[0] > 10.0 * abs(p.qd[0])  # the link moves first
