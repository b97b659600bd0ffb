"""Gains within physical bounds (issue 23, finding 4): every gain of the ``controller`` section has a
bound (control/gains.py BOUNDS, TORQUE_BOUNDS), in the config and at run time; a runtime change that
would saturate the torque at the current state is refused with the figure; applied gains ramp in."""

from __future__ import annotations

import math

import can
import numpy as np
import pytest

from ndoarm.config import ConfigError, load_yaml
from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.control.gains import BOUNDS, TORQUE_BOUNDS, parse_controller
from ndoarm.daemon import RequestError, load_config
from ndoarm.daemon.gains import as_section, change
from ndoarm.daemon.safety import State
from ndoarm.daemon.tuning import GAINS_RAMP_S, ramp_in
from ndoarm.schema import DAEMON_SECTIONS
from ndoarm.sim.config import SimConfig
from ndoarm.sim.inject import OP_CONTACT, make_inject

from .conftest import CONFIGS, ROOT

HANG = (0.0, -1.5707963, 0.0)
INJECT_ID = 0x1F0ADA00  # the simulated arm's injection frames (sim/inject.py)
# finding 4's absurd values, each with the bound its error must name
ABSURD = [
    ("reaching.k1", [1e300, 0.3, 0.1], r"controller\.reaching\.k1\[0\]: .*exceeds the torque limit 18 N m"),
    ("observer.gain", 1e9, r"controller\.observer\.gain: expected a number > 0 <= 10000, got 1000000000"),
    (
        "observer.bandwidth",
        1e12,
        r"controller\.observer\.bandwidth: expected a number > 0 <= 500, got 1000000000000",
    ),
    ("friction_ff.coulomb", 1e6, r"controller\.friction_ff\.coulomb: .*exceeds the torque limit 18 N m"),
]


def _platform() -> dict:
    return load_yaml(CONFIGS / "platform.yaml")["controller"]


@pytest.mark.parametrize(("key", "value", "error"), ABSURD)
def test_an_absurd_gain_is_refused_in_the_config_naming_the_key_and_the_bound(key, value, error):
    sec = _platform()
    a, b = key.split(".")
    sec[a][b] = value
    with pytest.raises(ConfigError, match=error):
        parse_controller(sec)


@pytest.mark.parametrize(("key", "value", "error"), ABSURD)
def test_an_absurd_gain_is_refused_at_run_time_naming_the_key_and_the_bound(key, value, error):
    cfg = load_config(CONFIGS / "platform.yaml")
    c, lim, nom = cfg.controller, cfg.safety.torque_limit, cfg.arm.scaled(cfg.controller.hbar)
    with pytest.raises(ConfigError, match=error):
        change(c, {key: value}, lim, nom)


def test_torque_bounds_are_checked_against_the_changed_torque_limit():
    cfg = load_config(CONFIGS / "platform.yaml")
    c, lim, nom = cfg.controller, cfg.safety.torque_limit, cfg.arm.scaled(cfg.controller.hbar)
    change(c, {"friction_ff.coulomb": [3.0, 3.0, 3.0]}, lim, nom)  # 2 x 3 (8k) <= 7
    with pytest.raises(ConfigError, match=r"friction_ff\.coulomb\[0\]: .* exceeds the torque limit 5 N m"):
        change(c, {"friction_ff.coulomb": [3.0, 3.0, 3.0], "torque_limit": [5.0, 18.0, 7.0]}, lim, nom)


def test_every_key_of_the_section_has_a_bound_and_the_shipped_configs_are_inside():
    from ndoarm.config import flatten

    flat = flatten(as_section(parse_controller({})))
    keys = {k for k, v in flat.items() if not isinstance(v, bool | str)}  # flags and choices: no range
    bounded = set(BOUNDS) | {t.key for t in TORQUE_BOUNDS}
    assert keys <= bounded, sorted(keys - bounded)
    for b in BOUNDS.values():
        assert b.source in ("CHOSEN", "FOUND", "derived") and b.why
    for p in [*sorted((ROOT / "configs").glob("*.yaml")), *sorted((ROOT / "src/ndoarm/data").glob("*.yaml"))]:
        d = load_yaml(p)
        if "controller" in d:
            parse_controller(d["controller"])
            over = d.get("continuous_overrides")
            if over:
                from ndoarm.config import deep_merge

                parse_controller(deep_merge(d["controller"], over))
        if DAEMON_SECTIONS & set(d):  # a daemon's config (sim, vcan, can0); not a bare parameter set
            load_config(p)


def test_a_parameter_set_with_gains_beyond_its_motors_is_no_daemon_config():
    """paper-sim has no actuator limit (as the paper); its joints' motors give ndod one, which its gains
    exceed: ndod refuses it, naming the gain, the torque it commands and the motors' limit."""
    with pytest.raises(
        ConfigError, match=r"controller\.reaching\.k1(\[0\])?: .* exceeds the torque limit 18 N m"
    ):
        load_config("paper-sim")


def test_absurd_k1_in_hold_is_refused_and_the_arm_holds(rig):
    r = rig(SimConfig(pace="lockstep", q0=HANG))
    d = r.daemon
    d.enable()
    r.wait_sim_time(d.t + 0.2)
    with pytest.raises(ConfigError, match=r"controller\.reaching\.k1\[0\]"):
        d.gains({"reaching.k1": [1e300, 0.3, 0.1]})
    n0 = d.ring.count
    r.wait_sim_time(d.t + 0.4)
    rows, _, _ = d.ring.read(n0)
    assert d.state == State.HOLD and np.abs(rows[:, 17:20]).max() < 2.0  # nowhere near 18 N m


def test_a_change_that_would_saturate_at_the_current_state_is_refused_with_the_figure(rig):
    # the yaw holds against 5 N m, pushed once it holds: a push from t = 0 spun the free yaw for as many
    # IDLE cycles as the loop ran before enable (6.9 rad on a loaded machine, then enable was refused)
    r = rig(SimConfig(pace="lockstep", q0=HANG, inject_id=INJECT_ID))
    d = r.daemon
    d.enable()
    t_push = d.t
    r.spy_bus.send(
        can.Message(arbitration_id=INJECT_ID, is_extended_id=True, data=make_inject(OP_CONTACT, 0, 5.0))
    )
    r.wait(lambda d: abs(d.status()["joints"][0]["tau"]) > 4.0, "the yaw holding against the push")
    assert d.t > t_push
    r.wait_sim_time(d.t + 0.5)
    before = as_section(d.controller.cfg)
    with pytest.raises(RequestError, match=r"joint 0 \(yaw\) -?[45]\.\d N m, .*torque limit 3 N m") as ei:
        d.gains({"torque_limit": [3.0, 18.0, 7.0]})
    assert ei.value.code == "bad_argument" and "at the current state" in ei.value.message
    assert as_section(d.controller.cfg) == before and d.state == State.HOLD
    d.gains({"torque_limit": [9.0, 18.0, 7.0]})  # room to hold: taken
    assert d.controller.cfg.torque_limit == (9.0, 18.0, 7.0)


def test_applied_gains_ramp_in_from_the_old_law_to_the_new(platform_arm):
    cfg = load_config(CONFIGS / "platform.yaml").controller
    new_cfg = parse_controller(
        {**_platform(), "reaching": {**_platform()["reaching"], "k2": [2.0, 2.0, 1.0]}}
    )
    old = make_controller(cfg, platform_arm)
    new = make_controller(new_cfg, platform_arm)
    state = ArmState((0.05, -1.0, 0.3), (0.1, 0.0, -0.1))  # an error, so the two laws differ
    ref = RefSample((0.0, -1.0, 0.2), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    dhat = (0.2, -0.1, 0.05)
    t_old, t_new = np.array(old.law(state, ref, dhat)), np.array(new.law(state, ref, dhat))
    assert np.abs(t_new - t_old).max() > 0.1
    n = ramp_in(new, old)
    assert n == round(GAINS_RAMP_S * cfg.rate_hz)
    got = np.array([new.law(state, ref, dhat) for _ in range(n + 2)])
    want = [t_old + min(k / n, 1.0) * (t_new - t_old) for k in range(1, n + 3)]
    assert np.allclose(got, want, atol=1e-12)
    assert np.abs(np.diff(got, axis=0)).max() <= np.abs(t_new - t_old).max() / n + 1e-12  # no step
    assert "_law" not in vars(new)  # the ramp is over: the new law alone


def test_the_bounds_table_in_docs_lists_every_bound():
    text = (ROOT / "docs" / "controller.md").read_text()
    for key in [*BOUNDS, *(t.key for t in TORQUE_BOUNDS)]:
        assert f"`{key}`" in text, key
    assert math.isfinite(GAINS_RAMP_S)
