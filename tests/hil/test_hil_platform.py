"""HIL gate, the platform arm over the bus, each law once: NDO-LSMC tracks a short cut of the paper
trajectory (2.5 s of q_d = sin t, then its smooth stop) to HOLD with no fault and no rejected frame, then
runs it again and is stopped mid-motion (STOPPING, HOLD) and disabled (IDLE, zero torque); a second
daemon on the same bus is refused; NDO-BGFTSMC, its contact detection on, tracks the same cut until
a contact injected mid-motion (sim.inject_id, op 5) ends the run in a contact FAULT within 20 cycles, with
no false contact before it. In both runs the arm's ground truth follows the reference and every reply is
the true angle one period old.

These prove behaviour. The comparison of the laws on the whole paper trajectory over the bus (which law
tracks better) is an experiment: tests/hil/test_hil_experiment.py, run by `make hil-full`."""

from __future__ import annotations

import pytest

from .conftest import ACCEL, Hil
from .platform_runs import POSITION_LSB, Plan, run

DURATION = 2.5  # s of the paper trajectory: a reversal of joint 1 (t = pi/2) and its smooth stop
CONTACT_AT = 1.2  # s: qd_d = cos 1.2 = 0.36 rad/s, mid-motion, before the first reversal (see below)


def _print(*a: object) -> None:
    print(*a, flush=True)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict:
    hil = Hil(tmp_path_factory.mktemp("platform"))
    try:
        whole = run(hil, "ndo-lsmc", Plan(DURATION, (0.0, DURATION)), second=True, then_stop=True)
        contact = run(hil, "ndo-bgftsmc", Plan(DURATION, (0.0, CONTACT_AT - 0.1), CONTACT_AT))
        return {"whole": whole, "contact": contact}
    finally:
        hil.close()


def test_a_second_daemon_on_the_bus_is_refused(runs):
    code, log = runs["whole"]["second"]
    assert code == 5 and "another_controller" in log, (code, log[-1500:])


def test_a_trajectory_runs_to_hold_with_no_fault(runs):
    m = runs["whole"]
    _print(f"HIL ({ACCEL}): {m['tracked_s']:.3f} s tracked, faults {m['faults']}, rejected {m['rejected']}")
    assert m["tracked_s"] >= DURATION - 2e-3, m["tracked_s"]  # the cut trajectory, its stop, then HOLD
    assert m["faults"] == 0 and m["rejected"] == 0 and m["sim_exit"] == 0, m
    assert m["max_e"] < 0.01, m["max_e"]


def test_a_running_trajectory_stops_to_hold_and_disables_to_idle(runs):
    s = runs["whole"]["stop"]
    _print(f"HIL ({ACCEL}): stop -> {s['stop_answered']} -> {s['held']}; disable -> {s['disable_answered']}")
    assert s["stop_answered"] == "STOPPING" and s["held"] == "HOLD", s
    assert s["disable_answered"] == "IDLE" and all(abs(x) < 1e-9 for x in s["idle_tau"]), s
    assert runs["whole"]["faults"] == 0, runs["whole"]  # stats read after the stop and the disable


def test_the_arm_itself_tracks_the_reference_and_replies_are_one_period_old(runs):
    """The simulated arm's ground truth (not the replies): its true angles followed the reference, and
    every reply the daemon recorded is the true angle one period before, within half a position LSB:
    the one-sample-old, quantized feedback that the prediction (8g) and the cells (8h) are built on."""
    for name, m in runs.items():
        _print(f"HIL ({ACCEL}) {name}: max |q_true - q_ref| after 1 s {m['truth_max_e']} rad")
        _print(f"HIL ({ACCEL}) {name}: max |q_reply(t) - q_true(t - T)| {m['reply_vs_truth']} rad")
        assert max(m["truth_max_e"]) < 0.01, (name, m["truth_max_e"])
        assert max(m["reply_vs_truth"]) <= 0.5 * POSITION_LSB + 1e-6, (name, m["reply_vs_truth"])


def test_a_contact_mid_motion_faults_within_20_cycles(runs):
    b = runs["contact"]
    _print(f"HIL ({ACCEL}): contact -> {b['fault']}, {b['cycles']} cycles after the arm took it")
    assert b["fault"].startswith("contact: joint 1 (shoulder)"), b["fault"]
    assert b["t_inject"] >= b["t_track"] + CONTACT_AT - 0.005, b  # mid-motion, as meant
    assert b["fault_t"] >= b["t_inject"], b  # no false contact before it (the dict: stale cycles, D_hat)
    assert b["cycles"] <= 20, b
    assert b["max_e"] < 0.01, b["max_e"]  # it tracked until the contact
