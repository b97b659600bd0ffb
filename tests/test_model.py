"""Model tests: the closed forms of docs/controller.md 2.1 against their defining properties."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ndoarm.config import ConfigError
from ndoarm.control.model import (
    ArmParams,
    consts,
    coriolis_matrix,
    forward_dynamics,
    friction,
    gravity,
    kinetic_energy,
    mass_matrix,
    potential_energy,
)
from ndoarm.control.params import load_arm
from ndoarm.control.plant import rk4_hold

from .conftest import CONFIGS


def _arms(paper_arm, platform_arm):
    from dataclasses import replace

    return [paper_arm, platform_arm, replace(platform_arm, payload_mass=0.3)]


def test_load_arm_reads_both_parameter_sets():
    paper = load_arm(str(CONFIGS / "paper-sim.yaml"))
    platform = load_arm(str(CONFIGS / "platform.yaml"))
    assert paper.link_masses == (2.0, 1.5, 1.0)
    assert platform.link_masses == (0.2, 0.52, 0.1)
    assert platform.link_lengths == (0.08, 0.19, 0.14)
    assert platform.rotor_inertia[0] > 0.0


def test_mass_matrix_symmetric_positive_definite(paper_arm, platform_arm, rng):
    for arm in _arms(paper_arm, platform_arm):
        for _ in range(500):
            M = mass_matrix(arm, rng.uniform(-np.pi, np.pi, 3))
            assert np.allclose(M, M.T, atol=0.0)
            assert np.linalg.eigvalsh(M).min() > 0.0


def test_rotor_inertia_adds_to_the_diagonal(paper_arm, rng):
    from dataclasses import replace

    r = (0.1, 0.2, 0.3)
    q = rng.uniform(-np.pi, np.pi, 3)
    diff = mass_matrix(replace(paper_arm, rotor_inertia=r), q) - mass_matrix(paper_arm, q)
    assert np.allclose(diff, np.diag(r))


def test_mdot_minus_2c_is_skew(paper_arm, platform_arm, rng):
    h = 1e-6
    for arm in _arms(paper_arm, platform_arm):
        worst = 0.0
        for _ in range(300):
            q = rng.uniform(-np.pi, np.pi, 3)
            qd = rng.uniform(-3, 3, 3)
            x = rng.uniform(-1, 1, 3)
            Mdot = (mass_matrix(arm, q + h * qd) - mass_matrix(arm, q - h * qd)) / (2 * h)
            N = Mdot - 2.0 * coriolis_matrix(arm, q, qd)
            scale = np.abs(Mdot).max() + 1e-12
            worst = max(worst, abs(x @ N @ x) / scale, np.abs(N + N.T).max() / scale)
        assert worst < 1e-7


def test_gravity_is_gradient_of_potential(paper_arm, platform_arm, rng):
    h = 1e-6
    for arm in _arms(paper_arm, platform_arm):
        for _ in range(200):
            q = rng.uniform(-np.pi, np.pi, 3)
            grad = np.array(
                [
                    (
                        potential_energy(arm, q + h * np.eye(3)[i])
                        - potential_energy(arm, q - h * np.eye(3)[i])
                    )
                    / (2 * h)
                    for i in range(3)
                ]
            )
            assert np.allclose(gravity(arm, q), grad, rtol=1e-6, atol=1e-8)


def test_coriolis_is_the_christoffel_form(paper_arm, rng):
    """C qd equals the Lagrangian velocity term Mdot qd - 1/2 d/dq (qd^T M qd)."""
    h = 1e-6
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 3)
        qd = rng.uniform(-2, 2, 3)
        Mdot = (mass_matrix(paper_arm, q + h * qd) - mass_matrix(paper_arm, q - h * qd)) / (2 * h)
        dT = np.array(
            [
                (
                    qd @ mass_matrix(paper_arm, q + h * np.eye(3)[i]) @ qd
                    - qd @ mass_matrix(paper_arm, q - h * np.eye(3)[i]) @ qd
                )
                / (4 * h)
                for i in range(3)
            ]
        )
        assert np.allclose(coriolis_matrix(paper_arm, q, qd) @ qd, Mdot @ qd - dT, atol=1e-6)


def test_fused_forward_dynamics_matches_public_functions(paper_arm, platform_arm, rng):
    for arm in _arms(paper_arm, platform_arm):
        k = consts(arm)
        for _ in range(300):
            q = rng.uniform(-np.pi, np.pi, 3)
            qd = rng.uniform(-3, 3, 3)
            qd[rng.integers(0, 3)] = 0.0  # exercise sgn(0) = 0
            tau = rng.uniform(-20, 20, 3)
            want = np.linalg.solve(
                mass_matrix(arm, q),
                tau - coriolis_matrix(arm, q, qd) @ qd - gravity(arm, q) - friction(arm, qd),
            )
            got = forward_dynamics(arm, k, tuple(q), tuple(qd), tuple(tau))
            assert np.allclose(got, want, rtol=1e-10, atol=1e-10)


def test_payload_is_a_point_mass_at_the_tip(platform_arm, rng):
    """Check the payload terms against kinetic energy computed from the tip's velocity directly."""
    from dataclasses import replace

    mp = 0.3
    with_p = replace(platform_arm, payload_mass=mp)
    _, l2, l3 = platform_arm.link_lengths
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 3)
        qd = rng.uniform(-2, 2, 3)

        def tip(q):
            rho = l2 * np.cos(q[1]) + l3 * np.cos(q[1] + q[2])
            z = l2 * np.sin(q[1]) + l3 * np.sin(q[1] + q[2])
            return np.array([rho * np.cos(q[0]), rho * np.sin(q[0]), z])

        h = 1e-6
        v = (tip(q + h * qd) - tip(q - h * qd)) / (2 * h)
        dT = kinetic_energy(with_p, q, qd) - kinetic_energy(platform_arm, q, qd)
        assert dT == pytest.approx(0.5 * mp * v @ v, rel=1e-6, abs=1e-12)
        dU = potential_energy(with_p, q) - potential_energy(platform_arm, q)
        assert dU == pytest.approx(platform_arm.gravity * mp * tip(q)[2], rel=1e-9, abs=1e-12)


def test_friction_viscous_plus_coulomb(paper_arm):
    assert np.allclose(friction(paper_arm, [1.0, -2.0, 0.0]), [10 + 30, -16 - 22, 0.0])


@pytest.mark.parametrize("which", ["paper", "platform", "payload"])
def test_unforced_frictionless_plant_conserves_energy(which, paper_arm, platform_arm):
    from dataclasses import replace

    arm = {"paper": paper_arm, "platform": platform_arm, "payload": replace(platform_arm, payload_mass=0.3)}[
        which
    ]
    arm = replace(arm, viscous=(0, 0, 0), coulomb=(0, 0, 0))
    x = (0.3, 0.4, -0.5, 0.8, -0.6, 1.0)

    def energy(x):
        return kinetic_energy(arm, x[:3], x[3:]) + potential_energy(arm, x[:3])

    e0 = energy(x)
    dt = 1e-4
    worst = 0.0
    for _ in range(100):  # 100 x 0.1 s = 10 s
        x = rk4_hold(arm, x, (0.0, 0.0, 0.0), dt, 1000)
        worst = max(worst, abs(energy(x) - e0))
    # relative to the energy scale of the motion (kinetic + potential swing)
    scale = abs(e0) + kinetic_energy(arm, (0.3, 0.4, -0.5), (0.8, -0.6, 1.0))
    assert worst / scale < 1e-6


def test_bad_arm_values_are_refused():
    with pytest.raises(ValueError, match="link_masses"):
        ArmParams(link_masses=(1.0, -1.0, 1.0), link_lengths=(1, 1, 1), yaw_inertia=0.1)
    with pytest.raises(ValueError, match="yaw_inertia"):
        ArmParams(link_masses=(1, 1, 1), link_lengths=(1, 1, 1), yaw_inertia=math.nan)


def test_load_arm_names_the_bad_key(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("arm:\n  link_masses: [1, 2, x]\n  link_lengths: [1, 1, 1]\n  yaw_inertia: 0.1\n")
    with pytest.raises(ConfigError, match=r"arm\.link_masses\[2\]: expected a number >= 0 <= 1000, got 'x'"):
        load_arm(str(p))
    p.write_text(
        "arm:\n  link_masses: [1, 2, 3]\n  link_lengths: [1, 1, 1]\n  yaw_inertia: 0.1\n  colour: red\n"
    )
    with pytest.raises(ConfigError, match=r"arm\.colour: unknown key"):
        load_arm(str(p))
    p.write_text("arm:\n  link_masses: [1, 2, 3]\n  link_lengths: [1, 1]\n  yaw_inertia: 0.1\n")
    with pytest.raises(ConfigError, match=r"arm\.link_lengths: expected 3 numbers"):
        load_arm(str(p))
