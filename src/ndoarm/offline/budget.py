"""The comparison at a common torque budget (docs/controller.md, "Torque budget"): the budget, the
set-up that clamps every law at it, and the flags of a run against the budget and the actuator.

Pure functions; offline/compare.py runs the budgeted simulations and writes the tables."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from ndoarm.control.model import Vec3
from ndoarm.offline.scenario import SimSetup

REFERENCE = "ndo-bgftsmc"  # the law the comparison is about (the MSE reductions are against it)
OVER_REL = 1e-9  # CHOSEN: a peak counts as over a limit beyond this relative margin (a clamped peak
# equals its limit up to float rounding)


@dataclass(frozen=True, slots=True)
class Budget:
    """A torque budget per joint and where it comes from."""

    name: str  # the section's key in metrics.json: "motors" or "<controller>-peak"
    basis: str  # one sentence: what the budget is
    torque: Vec3


def actuator_peak(setup: SimSetup) -> Vec3:
    """The peak torque of each joint's motor (motor table): what the actuator can deliver."""
    m = setup.motors
    return (m[0].peak_torque, m[1].peak_torque, m[2].peak_torque)


def common_budget(setup: SimSetup, peaks: Mapping[str, Sequence[float]]) -> Budget:
    """The budget every law of a comparison is also run at: the motors' peak where the scenario drives
    its motors (``use_motor_torque_limits``), else the reference law's own peak per joint in the
    as-configured run (``peaks``: each controller's peak |tau| per joint), so that every other law is
    judged with the torque NDO-BGFTSMC needs. Without NDO-BGFTSMC, the first controller is the reference."""
    if setup.scenario.use_motor_torque_limits:
        return Budget("motors", "the motors' peak torque per joint (motor table)", actuator_peak(setup))
    if not peaks:
        raise ValueError("a budget from the laws' own peaks needs at least one controller's run")
    ref = REFERENCE if REFERENCE in peaks else next(iter(peaks))
    p = peaks[ref]
    basis = f"{ref}'s own peak torque per joint (the scenario has no actuator clamp)"
    return Budget(f"{ref}-peak", basis, (float(p[0]), float(p[1]), float(p[2])))


def with_budget(setup: SimSetup, torque: Sequence[float]) -> SimSetup:
    """The set-up with the controller's torque_limit lowered to ``torque`` per joint (never raised):
    the law's output is saturated there and the observer is fed the saturated torque, as on the motors."""
    lim = setup.controller.torque_limit
    new = (min(lim[0], torque[0]), min(lim[1], torque[1]), min(lim[2], torque[2]))
    return replace(setup, controller=replace(setup.controller, torque_limit=new))


def over(peak: Sequence[float], limit: Sequence[float]) -> list[bool]:
    """Per joint: does the peak exceed the limit."""
    return [p > lim * (1.0 + OVER_REL) for p, lim in zip(peak, limit, strict=True)]


def flags(peak: Sequence[float], budget: Sequence[float], actuator: Sequence[float]) -> dict[str, list]:
    """A run's peak against the budget (the ratio per joint; None for a budget of 0) and the actuator
    (over it or not)."""
    return {
        "peak_over_budget": [p / b if b > 0.0 else None for p, b in zip(peak, budget, strict=True)],
        "over_actuator": over(peak, actuator),
    }
