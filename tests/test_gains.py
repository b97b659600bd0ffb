"""Runtime gains: validated as at load (errors name the key), refused while the arm moves, applied
bumplessly (the torque does not step when the law changes; D-hat carries over an observer change),
logged with old and new values, persisted only with --save and read back at the next start."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ndoarm.config import ConfigError
from ndoarm.daemon import RequestError, load_config
from ndoarm.daemon.gains import as_section, change, load_saved, save
from ndoarm.daemon.safety import State
from ndoarm.sim.config import Disturbance, SimConfig

from .conftest import CONFIGS
from .support import LOG, Ndod, run

HANG = (0.0, -1.5707963, 0.0)


def test_a_change_is_validated_as_at_load_and_named_in_the_error():
    cfg = load_config(CONFIGS / "platform.yaml")
    c, lim, nom = cfg.controller, cfg.safety.torque_limit, cfg.arm.scaled(cfg.controller.hbar)
    new, diff, ev = change(c, {"reaching.k2": [0.7, 0.6, 0.3], "observer.gain": 1.2}, lim, nom)
    assert new.reaching.k2 == (0.7, 0.6, 0.3) and new.observer.gain == 1.2
    assert diff["reaching.k2"] == ([0.6, 0.6, 0.3], [0.7, 0.6, 0.3]) and ev["max_per_s"] > ev["min_per_s"] > 0
    with pytest.raises(ConfigError, match=r"controller.reaching.z: expected a number > 0 <= 1"):
        change(c, {"reaching.z": 3}, lim, nom)
    with pytest.raises(ConfigError, match=r"controller.reaching.k9: no such gain \(known: reaching.mu1"):
        change(c, {"reaching.k9": 1}, lim, nom)
    with pytest.raises(ConfigError, match=r"controller.rate_hz: not a runtime gain"):
        change(c, {"rate_hz": 500}, lim, nom)
    with pytest.raises(ConfigError, match=r"controller.torque_limit\[2\]: 9 N m exceeds the safety limit 7"):
        change(c, {"torque_limit": [18, 18, 9]}, lim, nom)


@pytest.mark.parametrize(
    "key, value",
    [
        ("notch.frequency_hz", [0, 100, 0]),
        ("backlash.play", [0, 0.003, 0]),
        ("payload.start_kg", 0.2),
        ("ripple_ff.start_sin", [0, 0.1, 0]),
    ],
)
def test_the_plants_compensations_are_set_by_config_not_while_running(key, value):
    """A hostile review found each of these stepping the torque when changed while running (a notch's
    filter starting from zero, the law's position shifted by the play, the ripple's start thrown away)."""
    cfg = load_config(CONFIGS / "platform.yaml")
    c, lim, nom = cfg.controller, cfg.safety.torque_limit, cfg.arm.scaled(cfg.controller.hbar)
    with pytest.raises(ConfigError, match=rf"controller.{key}: not a runtime gain"):
        change(c, {key: value}, lim, nom)


def test_saved_gains_are_read_back_over_the_config(tmp_path):
    cfg = load_config(CONFIGS / "platform.yaml")
    c = cfg.controller
    new, _, _ = change(c, {"gftsm.alpha": [6, 7, 8]}, cfg.safety.torque_limit, cfg.arm)
    save(tmp_path / "g.yaml", new)
    back = load_saved(tmp_path / "g.yaml", c, LOG)
    assert back is not None and as_section(back) == as_section(new)
    assert load_saved(tmp_path / "none.yaml", c, LOG) is None


def test_gains_change_bumplessly_in_hold_and_are_refused_while_running(rig):
    push = Disturbance("step", 0, torque=1.0, time=0.0)  # D-hat ~ 1 N m in HOLD: a reset would show
    r = rig(SimConfig(pace="lockstep", q0=HANG, disturbances=(push,)))
    d = r.daemon
    d.enable()
    r.wait_sim_time(d.t + 0.5)
    n0 = d.ring.count - 300  # the cycles before the swap too (the ring keeps them)
    res = d.gains({"reaching.k2": [0.9, 0.9, 0.45], "observer.gain": 1.2})
    assert set(res["changed"]) == {"reaching.k2", "observer.gain"} and d.controller.cfg.observer.gain == 1.2
    r.wait_sim_time(d.t + 0.2)
    rows, _, _ = d.ring.read(n0)
    i = int(np.nonzero(rows[:, 0] == res["k"])[0][0])
    for cols in (slice(17, 20), slice(20, 23)):  # tau, D-hat: the swap is no step beyond the usual ones
        step = np.abs(np.diff(rows[:, cols], axis=0))  # step[i - 1]: from the cycle before the swap to it
        usual = np.maximum(step[max(0, i - 250) : i - 2].max(axis=0), step[i + 3 : i + 150].max(axis=0))
        # the law's own chatter (it grows with the new gains) is ~0.15 N m a cycle; a reset observer would
        # step by D-hat, ~1 N m here
        assert (step[i - 1 : i + 2].max(axis=0) <= 2.0 * usual + 0.01).all(), (step[i - 1 : i + 2], usual)
    d.start("paper")
    with pytest.raises(RequestError, match="gains change in IDLE, HOLD or FAULT, the daemon is RUNNING"):
        d.gains({"reaching.k2": [0.6, 0.6, 0.3]})
    assert d.state == State.RUNNING


def test_ndoctl_gains_show_set_save_and_the_next_start(tmp_path, capsys):
    state = tmp_path / "state"
    state.mkdir()
    d = Ndod(tmp_path, args=("--state-dir", str(state)))
    try:
        rc, out, _ = run(capsys, d.ctl("gains", "show"))
        assert rc == 0 and "reaching.k2" in out and "observer.gain" in out
        rc, _, err = run(capsys, d.ctl("gains", "set", "reaching.z=7"))
        assert rc == 2 and "controller.reaching.z" in err
        rc, _, err = run(capsys, d.ctl("gains", "set", "reaching.k1={a: 1, a: 2}"))
        assert rc == 2 and "a: given twice" in err, err
        rc, out, err = run(capsys, d.ctl("gains", "set", "reaching.k1=[0.4,0.4,0.1]", "--save"))
        assert rc == 0 and "reaching.k1: [0.3, 0.3, 0.1] -> [0.4, 0.4, 0.1]" in out and "saved to" in out, err
    finally:
        d.stop()
    log = (tmp_path / "ndod.log").read_text()
    ev = next(json.loads(x) for x in log.splitlines() if '"event": "gains"' in x)
    assert ev["changed"]["reaching.k1"] == {"old": [0.3, 0.3, 0.1], "new": [0.4, 0.4, 0.1]}
    d2 = Ndod(tmp_path, args=("--state-dir", str(state)))
    try:
        rc, out, _ = run(capsys, d2.ctl("gains", "show", "--json"))
        assert json.loads(out)["result"]["gains"]["reaching"]["k1"] == [0.4, 0.4, 0.1]
    finally:
        d2.stop()
