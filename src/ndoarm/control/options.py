"""The ``controller`` section's options beyond the paper that a real arm's imperfections call for (issue
26; docs/controller.md 8m, 8o, 8p, 8q), each off by default, each key within its bound (control/bounds.py)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from ndoarm.config import Key, Vec3
from ndoarm.control.bounds import key as _b


@dataclass(frozen=True, slots=True)
class RippleFfConfig:  # eq. 8m (docs/controller.md), CHOSEN; off by default
    enabled: Annotated[bool, Key("learn the motors' torque ripple on line and feed it forward (8m)")] = False
    cycles: Annotated[
        Vec3,
        _b("ripple_ff.cycles", "periods per joint revolution (pole pairs x gear ratio; 0: none)", "1/rev"),
    ] = (0.0, 0.0, 0.0)
    gain: Annotated[float, _b("ripple_ff.gain", "the LMS rate (CHOSEN 8)", "1/s")] = 8.0
    min_rate_hz: Annotated[
        float, _b("ripple_ff.min_rate_hz", "learn only while the ripple passes this fast (CHOSEN 10)", "Hz")
    ] = 10.0
    max_amplitude: Annotated[
        Vec3, _b("ripple_ff.max_amplitude", "the learned ripple's bound per joint (CHOSEN 1)", "N m")
    ] = (1.0, 1.0, 1.0)
    start_sin: Annotated[Vec3, _b("ripple_ff.start_sin", "a_j to start from (identify ripple)", "N m")] = (
        0.0,
    ) * 3
    start_cos: Annotated[Vec3, _b("ripple_ff.start_cos", "b_j to start from (identify ripple)", "N m")] = (
        0.0,
    ) * 3


@dataclass(frozen=True, slots=True)
class NotchConfig:  # eq. 8o (docs/controller.md), CHOSEN; off by default
    frequency_hz: Annotated[
        Vec3, _b("notch.frequency_hz", "the torque's notch per joint at its gear mode (0: none)", "Hz")
    ] = (0.0, 0.0, 0.0)
    q: Annotated[Vec3, _b("notch.q", "its quality: the width is frequency / q (CHOSEN 1)")] = (1.0,) * 3


@dataclass(frozen=True, slots=True)
class BacklashConfig:  # eq. 8p (docs/controller.md), CHOSEN; off by default
    play: Annotated[
        Vec3, _b("backlash.play", "the gear's play per joint the law compensates (0: none)", "rad")
    ] = (0.0, 0.0, 0.0)
    torque_band: Annotated[
        Vec3, _b("backlash.torque_band", "the model torque over which the flank switches (CHOSEN 0.2)", "N m")
    ] = (0.2, 0.2, 0.2)


@dataclass(frozen=True, slots=True)
class PayloadConfig:  # eq. 8q (docs/controller.md), CHOSEN; off by default
    estimate: Annotated[bool, Key("estimate the payload on line and put it into the model (8q)")] = False
    start_kg: Annotated[float, _b("payload.start_kg", "the payload the model starts with", "kg")] = 0.0
    max_kg: Annotated[
        float, _b("payload.max_kg", "the largest payload estimated: the arm's rating", "kg")
    ] = 1.0
    forget_s: Annotated[float, _b("payload.forget_s", "the estimate's memory (CHOSEN 2)", "s")] = 2.0
    apply_s: Annotated[float, _b("payload.apply_s", "how often the model takes it (CHOSEN 0.05)", "s")] = 0.05
    max_rate: Annotated[
        float, _b("payload.max_rate", "how fast the model's payload may change (CHOSEN 1)", "kg/s")
    ] = 1.0
    min_excitation: Annotated[
        float, _b("payload.min_excitation", "|Y| below which nothing is learned (CHOSEN 0.5)", "N m/kg")
    ] = 0.5
    p0: Annotated[float, _b("payload.p0", "the estimate's initial variance (CHOSEN 1)", "kg^2")] = 1.0
