"""ndoctl identify friction: the sweeps as plans (pure), the fit, and the whole procedure against ndod
with the embedded simulated arm, whose friction is known (configs/platform.yaml: F_c 0.2 / 0.2 / 0.1 N m,
F_v 0.05 / 0.05 / 0.03 N m s/rad)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from ndoarm.cli import main as ndoctl
from ndoarm.identify.friction import fit, sweep

from .support import Ndod, wait_until

HOLD = (0.0, -1.2, 0.3)


def test_a_sweep_goes_out_and_back_at_constant_speed_from_rest_to_rest():
    sw = sweep(1, 0.4, HOLD, -1.6, -0.8)
    assert sw.q[0, 1] == pytest.approx(-1.6) and sw.q[-1, 1] == pytest.approx(-1.6, abs=1e-6)
    assert sw.qd[0, 1] == 0.0 and sw.qd[-1, 1] == 0.0
    assert sw.q[:, 1].max() == pytest.approx(-0.8, abs=2e-3)
    assert np.all(sw.q[:, [0, 2]] == np.array([HOLD[0], HOLD[2]]))  # the others held
    (a0, a1, up), (b0, b1, down) = sw.windows
    assert a1 < b0 < b1
    assert up == 0.4 and down == -0.4
    cruise = (sw.t > a0 + 0.01) & (sw.t < a1 - 0.01)
    assert np.allclose(sw.qd[cruise, 1], 0.4)
    # the plan is consistent: q is the integral of qd
    assert np.allclose(np.diff(sw.q[:, 1]), 0.5 * (sw.qd[1:, 1] + sw.qd[:-1, 1]) * np.diff(sw.t), atol=1e-4)


def test_a_band_too_short_for_the_speed_names_the_joint_and_what_it_needs():
    with pytest.raises(ValueError, match=r"joint 2: a band of 0.1 rad is too short for 1 rad/s"):
        sweep(2, 1.0, HOLD, 0.0, 0.1)


def test_the_fit_recovers_coulomb_and_viscous_from_the_half_differences():
    v = [0.1, 0.2, 0.4, 0.6]
    fc, fv, rms = fit(v, [0.3 + 0.07 * x for x in v])
    assert fc == pytest.approx(0.3) and fv == pytest.approx(0.07) and rms < 1e-12


def test_identify_friction_on_the_embedded_arm(tmp_path):
    d = Ndod(tmp_path)
    try:
        assert ndoctl(d.ctl("enable")) == 0
        out = tmp_path / "friction.yaml"
        code = ndoctl(
            d.ctl(
                "identify", "friction", "--config", str(d.cfg), "--joint", "1", "--joint", "2",
                "--speeds", "0.3,0.6", "--band", "0.8", "--out", str(out),
            )
        )  # fmt: skip
        assert code == 0
        frag = yaml.safe_load(out.read_text())["controller"]["friction_ff"]
        assert frag["coulomb"][1] == pytest.approx(0.2, rel=0.05)
        assert frag["coulomb"][2] == pytest.approx(0.1, rel=0.05)
        assert frag["viscous"][1] == pytest.approx(0.05, rel=0.2)
        assert frag["viscous"][2] == pytest.approx(0.03, rel=0.2)
        # the joint not identified keeps the configured value
        assert frag["coulomb"][0] == pytest.approx(0.2)
        st = d.status()
        assert st["state"] == "HOLD" and not any(t["name"].startswith("identify") for t in _list(d))
    finally:
        d.stop()


def test_identify_refuses_unless_the_arm_is_held(tmp_path, capsys):
    d = Ndod(tmp_path)
    try:
        assert ndoctl(d.ctl("identify", "friction", "--config", str(d.cfg))) == 1
        assert "enable it (HOLD)" in capsys.readouterr().err
    finally:
        d.stop()


def _list(d):
    from ndoarm.client import Arm

    with Arm(d.sock) as arm:
        return arm.trajectories()


def test_speeds_must_be_positive_numbers(capsys):
    with pytest.raises(SystemExit):
        ndoctl(["identify", "friction", "--speeds", "0.1,-2"])
    assert "expected positive speeds" in capsys.readouterr().err


def test_a_fault_during_a_sweep_ends_the_identification_at_once(tmp_path, capsys):
    import threading

    from ndoarm.client import Arm

    d = Ndod(tmp_path)
    try:
        assert ndoctl(d.ctl("enable")) == 0
        argv = ["identify", "friction", "--config", str(d.cfg), "--joint", "0", "--speeds", "0.1"]
        got: list[int] = []
        th = threading.Thread(target=lambda: got.append(ndoctl(d.ctl(*argv, "--out", str(tmp_path / "f")))))
        th.start()
        with Arm(d.sock) as arm:
            wait_until(lambda: arm.status()["state"] == "RUNNING", "the identification's run", 30)
            arm.estop()
        th.join(30)
        assert got == [1]
        assert "ended in FAULT: estop" in capsys.readouterr().err
    finally:
        d.stop()


# --- identify ripple (issue 26) ---------------------------------------------------------------


def test_the_ripple_fit_recovers_amplitude_and_phase_and_needs_periods():
    from ndoarm.identify.ripple import fit_ripple

    rng = np.random.default_rng(7)
    print("seed 7")
    q = np.linspace(0.0, 0.3, 3000)
    v = np.where(np.arange(q.size) % 2 == 0, 0.1, -0.1)
    n, a, b = 189.0, 0.04, -0.03  # the ripple r = a sin + b cos; the loop's torque pushes against it
    y = 0.5 + 0.2 * np.sign(v) - (a * np.sin(n * q) + b * np.cos(n * q)) + rng.normal(0.0, 0.01, q.size)
    fa, fb, rms = fit_ripple(q, v, y, n)
    assert fa == pytest.approx(a, abs=2e-3) and fb == pytest.approx(b, abs=2e-3) and rms < 0.012
    with pytest.raises(ValueError, match="of the ripple's periods; at least 3 are needed"):
        fit_ripple(q[:30], v[:30], y[:30], n)


def test_identify_ripple_on_the_embedded_arm(tmp_path):
    """The shoulder's motor (AK80-9: 21 pole pairs behind 9:1, 189 periods a revolution) with a 0.1 N m
    ripple; the fragment starts the feed-forward from it."""
    extra = "arm: {ripple: {amplitude: [0.0, 0.1, 0.0], cycles: [0.0, 189.0, 0.0]}}\n"
    d = Ndod(tmp_path, yaml=extra)
    try:
        assert ndoctl(d.ctl("enable")) == 0
        out = tmp_path / "ripple.yaml"
        code = ndoctl(
            d.ctl(
                "identify", "ripple", "--config", str(d.cfg), "--joint", "1",
                "--speeds", "0.1", "--band", "0.3", "--out", str(out),
            )
        )  # fmt: skip
        assert code == 0
        frag = yaml.safe_load(out.read_text())["controller"]
        rf = frag["ripple_ff"]
        print("identified", rf)
        # the plant's ripple is +0.1 sin(189 q): the start is a = +0.1, b = 0 (a sign or phase flip fails)
        assert rf["start_sin"][1] == pytest.approx(0.1, rel=0.1) and abs(rf["start_cos"][1]) < 0.01
        assert rf["cycles"][1] == pytest.approx(189.0) and rf["enabled"] is True
        assert frag["observer"]["kind"] == "momentum"
        assert rf["start_sin"][0] == 0.0 and rf["start_cos"][2] == 0.0  # joints not identified: as configured
        from ndoarm.daemon.config import load_config

        merged = tmp_path / "merged.yaml"
        merged.write_text(f"extends: {d.cfg}\n" + out.read_text())
        assert load_config(merged).controller.ripple_ff.start_sin[1] == rf["start_sin"][1]  # it loads
    finally:
        d.stop()


def test_identify_ripple_refuses_a_bad_cycles_list(tmp_path, capsys):
    d = Ndod(tmp_path)
    try:
        assert ndoctl(d.ctl("enable")) == 0
        assert ndoctl(d.ctl("identify", "ripple", "--config", str(d.cfg), "--cycles", "1,2")) == 2
        assert "--cycles takes 3 numbers" in capsys.readouterr().err
        # at 0.6 rad/s the AK80-9's ripple passes at 18 Hz, where the loop no longer follows it (a review
        # measured 0.165 for 0.1 N m at 0.4 rad/s)
        assert (
            ndoctl(d.ctl("identify", "ripple", "--config", str(d.cfg), "--joint", "1", "--speeds", "0.6"))
            == 2
        )
        assert "passes faster than 3.5 Hz (at most 0.116 rad/s" in capsys.readouterr().err
    finally:
        d.stop()
