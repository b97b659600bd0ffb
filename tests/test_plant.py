"""The true plant (control/plant.py): stick-slip friction (docs/controller.md eq. 2.3a) and the step it is
taken at (3.1), for the offline sampled mode and the simulated arm alike (issue 25 item 2)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from ndoarm.control.model import ArmParams, consts
from ndoarm.control.plant import accel_mode, decide, plant_accel, rk4_hold, step
from ndoarm.offline.compare import controller_metrics
from ndoarm.offline.scenario import load_setup
from ndoarm.offline.simulate import simulate

REFERENCE_HZ = 10_000.0


def _yaw_only(arm):
    """No gravity, pitch joints horizontal: the yaw joint alone moves (d2 = d3 = 0 at q2 = q3 = 0, so its
    velocity puts no torque on the others, and they stay stuck)."""
    return replace(arm, gravity=0.0)


def test_a_joint_at_rest_sticks_within_the_static_level_and_breaks_away_beyond(platform_arm):
    arm = _yaw_only(platform_arm)
    fc = arm.coulomb[0]
    x0 = (0.2, 0.0, 0.0, 0.0, 0.0, 0.0)
    held = rk4_hold(arm, x0, (0.95 * fc, 0.0, 0.0), 1e-3, 200)
    assert held == x0  # exactly at rest: no creep, no chatter
    k = consts(arm)
    m11 = k.I1 + k.a + k.b + k.c  # M11 at q2 = q3 = 0
    mode, acc = plant_accel(arm, x0, (1.05 * fc, 0.0, 0.0))
    assert mode == (1, 0, 0) and acc[0] == pytest.approx(0.05 * fc / m11)
    mode, acc = plant_accel(arm, x0, (-1.05 * fc, 0.0, 0.0))
    assert mode == (-1, 0, 0) and acc[0] == pytest.approx(-0.05 * fc / m11)


@pytest.mark.parametrize("dt", [1e-3, 5e-4, 1e-4])
def test_a_coasting_joint_stops_where_coulomb_and_viscous_friction_stop_it_and_stays(platform_arm, dt):
    """m v' = -eta v - F_c from v0: it stops after (m / eta) ln(1 + eta v0 / F_c), having travelled
    (m / eta) (v0 - (F_c / eta) ln(1 + eta v0 / F_c)); with sgn friction it would chatter about zero."""
    arm = _yaw_only(platform_arm)
    k = consts(arm)
    m, eta, fc, v0 = k.I1 + k.a + k.b + k.c, arm.viscous[0], arm.coulomb[0], 0.5
    t_stop = m / eta * math.log(1.0 + eta * v0 / fc)
    travel = m / eta * (v0 - fc / eta * math.log(1.0 + eta * v0 / fc))
    x = rk4_hold(arm, (0.0, 0.0, 0.0, v0, 0.0, 0.0), (0.0, 0.0, 0.0), dt, round(2.0 * t_stop / dt))
    assert x[3] == 0.0 and x[0] == pytest.approx(travel, abs=1e-9)
    assert rk4_hold(arm, x, (0.0, 0.0, 0.0), dt, 100) == x


def test_a_stuck_shoulder_holds_its_elbow_partner_to_its_own_acceleration(platform_arm):
    """M couples joints 2 and 3: with joint 2 stuck, joint 3 accelerates as m33 a3 = f3 - F3 (not as the
    2x2 solve with both free), and the torque holding joint 2 takes the coupling m23 a3."""
    arm = platform_arm
    x0 = (0.0, 0.3, 0.2, 0.0, 0.0, 0.0)
    _, acc0 = plant_accel(arm, x0, (0.0, 0.0, 0.0))
    k = consts(arm)
    c23 = math.cos(0.5)
    g2 = k.g2 * math.cos(0.3) + k.g3 * c23
    # hold joint 2 against gravity, push joint 3 beyond its static level
    tau = (0.0, g2, k.g3 * c23 + 3.0 * arm.coulomb[2])
    mode, acc = plant_accel(arm, x0, tau)
    m33 = k.c + k.r3
    assert mode[1] == 0 and mode[2] == 1 and acc[1] == 0.0
    assert acc[2] == pytest.approx(2.0 * arm.coulomb[2] / m33)
    assert acc0[1] < 0.0  # without the holding torque the shoulder falls


def _flat(d: Any, pre: str = "") -> dict[str, Any]:
    if isinstance(d, dict):
        return {k: v for key, x in d.items() for k, v in _flat(x, f"{pre}{key}.").items()}
    if isinstance(d, list):
        return {k: v for i, x in enumerate(d) for k, v in _flat(x, f"{pre}{i}.").items()}
    return {pre[:-1]: d}


def _metrics(setup, variants=("run", "clean_step", "hold")) -> dict[str, Any]:
    tr = {v: simulate(setup, "ndo-bgftsmc", "sampled", variant=v) for v in variants}
    m = controller_metrics(setup, tr.get("run", tr[variants[0]]), tr.get("clean_step"), tr.get("hold"))
    out = _flat(m)
    out.pop("wall_s")
    if "run" not in variants:  # only the clean-step and hold metrics are this call's
        out = {k: v for k, v in out.items() if k.startswith(("clean_step", "hold_chatter"))}
    return out


def _off(a: dict[str, Any], ref: dict[str, Any], tol: float = 0.01) -> list[tuple[str, Any, Any]]:
    """The metrics of a beyond tol (relative) of ref's; counts, flags and None alike must be equal."""
    bad = []
    for key, r in ref.items():
        x = a[key]
        if isinstance(r, float) and isinstance(x, float):
            if (math.isnan(r) and math.isnan(x)) or abs(x - r) <= tol * abs(r):
                continue
        elif x == r:
            continue
        bad.append((key, x, r))
    return bad


def _at(setup, rate: float, q0: tuple[float, float, float] | None = None):
    sc = replace(setup.scenario, plant_rate_hz=rate, q0=q0 or setup.scenario.q0)
    return replace(setup, scenario=sc)


def test_every_paper_sim_metric_of_the_chosen_plant_step_is_within_1pct_of_the_10khz_reference():
    """docs/controller.md 3.1: NDO-BGFTSMC's run, clean step and hold, every metric of offline/metrics.py
    and offline/response.py (MSE, torque TV, D_hat noise, reversal response and glitch, clean step, hold
    chatter...), the scenario's plant step against 10 kHz."""
    s = load_setup("paper-sim", "sampled")
    assert s.scenario.plant_rate_hz == 2000.0
    cheap, ref = _metrics(s), _metrics(_at(s, REFERENCE_HZ))
    assert ref["hold_chatter.0.sign_changes_per_s"] is not None
    assert not _off(cheap, ref), _off(cheap, ref)


def test_every_platform_metric_of_the_chosen_plant_step_is_within_1pct_of_a_10khz_reference():
    """The platform's clean step and hold: every metric within 1 % of 10 kHz (the hold's chatter is
    0 / 0 / 0 at both: it was the sgn friction's, 12 / 7 / 12 at 2 kHz). Its tracking run's quantized
    closed loop takes one of a few discrete histories, and which one turns on less than a 1e-12 rad change
    of q0 (10 kHz from q0 and from q0 + 1e-12 rad on the shoulder differ by 27 % in the shoulder's MSE
    after 1 s): the run is held to within 1 % of the 10 kHz reference from either start."""
    s = load_setup("platform", "sampled")
    assert s.scenario.plant_rate_hz == 2000.0
    parts = ("clean_step", "hold")
    cheap, ref = _metrics(s, parts), _metrics(_at(s, REFERENCE_HZ), parts)
    assert not _off(cheap, ref), _off(cheap, ref)
    assert [ref[f"hold_chatter.{j}.sign_changes_per_s"] for j in range(3)] == [0.0, 0.0, 0.0]
    run = _metrics(s, ("run",))
    q0 = s.scenario.q0
    starts = (q0, (q0[0], q0[1] + 1e-12, q0[2]))
    refs = [_metrics(_at(s, REFERENCE_HZ, start), ("run",)) for start in starts]
    offs = [_off(run, r) for r in refs]
    assert min(len(o) for o in offs) == 0, offs


def test_the_platform_tracking_run_without_reply_quantization_is_within_1pct_of_10khz_every_metric():
    """The plant step's own error on the platform's tracking run, apart from the quantizer's: with the
    replies unquantized the closed loop is smooth (10 kHz from q0 and from q0 + 1e-12 rad give the same
    metrics), and every metric of the run at the chosen step is within 1 % of 10 kHz. The quantized run's
    spread between such starts (the test above) is the quantized loop's, not the plant step's."""
    s = load_setup("platform", "sampled")
    s = replace(s, scenario=replace(s.scenario, quantize=False))
    q0 = s.scenario.q0
    ref = _metrics(_at(s, REFERENCE_HZ), ("run",))
    nudged = _metrics(_at(s, REFERENCE_HZ, (q0[0], q0[1] + 1e-12, q0[2])), ("run",))
    assert not _off(nudged, ref, 1e-6), _off(nudged, ref, 1e-6)  # smooth: no discrete histories here
    run = _metrics(s, ("run",))
    assert len(run) > 30 and not _off(run, ref), _off(run, ref)


def _consistent(p: ArmParams, x, tau, mode, acc, r) -> list[str]:
    """What is wrong with a mode at a state where some joints are at rest (eq. 2.3a): a joint that slips
    from rest must accelerate the way it slips (else its friction pushes it), a stuck one must be held
    within F_s."""
    bad = []
    for j in (0, 1, 2):
        if x[3 + j] != 0.0 or p.coulomb[j] == 0.0:
            continue
        if mode[j] == 0 and abs(r[j]) > p.coulomb[j] * (1 + 1e-12):
            bad.append(f"joint {j + 1} stuck with |r| {abs(r[j]):.4g} > F_s {p.coulomb[j]}")
        if mode[j] != 0 and acc[j] * mode[j] < 0.0:
            bad.append(f"joint {j + 1} slips {mode[j]:+d} accelerating {acc[j]:+.4g}: friction pushes it")
    return bad


def test_a_joint_breaking_away_from_rest_is_never_pushed_by_its_friction():
    """Review finding: when the shoulder breaks away, the coupling can turn the elbow's acceleration
    against the direction it was set to slip in; friction then drives the joint. The mode decided at
    rest must be consistent for every joint at rest, and a step must not end with friction's work
    positive. Seeded states around the reviewer's reproducer (seed printed)."""
    arm = ArmParams((1.0, 1.0, 1.0), (0.3, 0.3, 0.3), 0.01, coulomb=(0.5,) * 3, viscous=(0.1,) * 3)
    k = consts(arm)
    x = (0.0, -0.30305, 0.90956, 0.0, 0.0, 0.0)
    tau = (5.774, -8.123, -9.433)
    mode, acc = decide(arm, k, x, tau)
    _, r = accel_mode(arm, k, x[:3], x[3:], tau, mode)
    assert not _consistent(arm, x, tau, mode, acc, r), (mode, acc, r)
    x1 = step(arm, k, x, tau, 5e-4)
    assert all(x1[3 + j] * mode[j] >= 0.0 for j in (0, 1, 2)), (mode, x1)
    seed = 20261221
    rng = np.random.default_rng(seed)
    for i in range(3000):
        xs = (*rng.uniform(-3, 3, 3), 0.0, 0.0, 0.0)
        ts = tuple(rng.uniform(-12, 12, 3))
        mode, acc = decide(arm, k, xs, ts)
        _, r = accel_mode(arm, k, xs[:3], xs[3:], ts, mode)
        assert not _consistent(arm, xs, ts, mode, acc, r), (seed, i, xs, ts, mode)
