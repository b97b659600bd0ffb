"""The offline simulator's set-up: a scenario (duration, sampling, quantization, the step) and a config
file's arm, nominal model, controller and motors."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from ndoarm.config import ConfigError, Key, Vec3, deep_merge, load, load_yaml, resolve_config
from ndoarm.control.gains import ControllerConfig, parse_controller
from ndoarm.control.model import ArmParams
from ndoarm.control.params import parse_arm, parse_hbar
from ndoarm.motor.joints import parse_joints
from ndoarm.motor.table import MotorModel
from ndoarm.trajectory import Sinusoid

MODES = ("continuous", "sampled")
_SINE = Sinusoid()  # the paper's reference (INFERRED): the trajectory's defaults
MAX_TORQUE = 1000.0  # N m, CHOSEN: far above any joint's (the paper's steps are 10, 8, 5 N m)
_ANGLE = 2.0 * math.pi  # rad: one turn either way (CHOSEN bound of an angle)


@dataclass(frozen=True, slots=True)
class Scenario:
    """The run the offline simulator does (built from ``ScenarioConfig``, where each key's meaning is)."""

    duration: float
    q0: Vec3
    trajectory: Sinusoid
    step_time: float
    step_torque: Vec3
    plant_rate_hz: float
    continuous_dt: float
    use_motor_torque_limits: bool
    clean_step_time: float
    clean_step_torque: Vec3
    hold_s: float
    quantize: bool
    continuous_coarsen: int
    late_replies: float = 0.0
    late_in_row: int = 0
    seed: int = 0


@dataclass(frozen=True, slots=True)
class TrajectoryConfig:
    """q_d,i(t) = offset_i + amplitude_i sin(omega_i t + phase_i) (trajectory/sources.py Sinusoid)."""

    kind: Annotated[Literal["sinusoid"], Key("the reference's shape")] = "sinusoid"
    amplitude: Annotated[
        Vec3, Key("per joint (bound one turn either way: CHOSEN)", "rad", -_ANGLE, _ANGLE, source="CHOSEN")
    ] = _SINE.amplitude
    omega: Annotated[
        Vec3, Key("per joint (bound 100 rad/s: CHOSEN, far above any arm's)", "rad/s", 0.0, 100.0)
    ] = _SINE.omega
    phase: Annotated[Vec3, Key("per joint (bound one turn either way: CHOSEN)", "rad", -_ANGLE, _ANGLE)] = (
        _SINE.phase
    )
    offset: Annotated[Vec3, Key("per joint (bound one turn either way: CHOSEN)", "rad", -_ANGLE, _ANGLE)] = (
        _SINE.offset
    )

    def sinusoid(self) -> Sinusoid:
        return Sinusoid(amplitude=self.amplitude, omega=self.omega, phase=self.phase, offset=self.offset)


_STEP_TORQUE = Key(
    f"the external joint torque from time on, per joint (bound {MAX_TORQUE:g}: CHOSEN)",
    "N m",
    -MAX_TORQUE,
    MAX_TORQUE,
    source="CHOSEN",
)


@dataclass(frozen=True, slots=True)
class DisturbanceStep:
    """The optional explicit disturbance step of the runs (--disturbance-step)."""

    time: Annotated[
        float, Key("when the step starts (bound 3600 s: CHOSEN, the longest duration)", "s", 0.0, 3600.0)
    ] = 1.57
    torque: Annotated[Vec3, _STEP_TORQUE] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class CleanStep:
    """The metric's known external step (docs/controller.md 5.5)."""

    time: Annotated[
        float,
        Key(
            "when the step starts (CHOSEN: 3 s, mid-motion (qd_d = cos 3 = -0.99), far from any reversal;"
            " bound 3600 s: CHOSEN, the longest duration)",
            "s",
            1.0,
            3600.0,
            source="CHOSEN",
        ),
    ] = 3.0
    torque: Annotated[Vec3, _STEP_TORQUE] = (0.0, 0.0, 0.0)  # zero: no clean-step run


@dataclass(frozen=True, slots=True)
class ScenarioConfig:
    """The ``scenario`` section; ``scenario()`` is the Scenario the offline simulator runs."""

    trajectory: TrajectoryConfig
    duration: Annotated[float, Key("the run's length", "s", 0.5, 3600.0)] = 10.0
    q0: Annotated[
        Vec3, Key("the initial joint angles (bound one turn either way: CHOSEN)", "rad", -_ANGLE, _ANGLE)
    ] = (0.0, 0.0, 0.0)
    disturbance_step: DisturbanceStep = field(default_factory=DisturbanceStep)
    plant_rate_hz: Annotated[
        float, Key("sampled mode: the plant's RK4 rate (bound 1 MHz: CHOSEN)", "Hz", 1000.0, 1e6)
    ] = 10000.0
    continuous_dt: Annotated[
        float,
        Key("continuous mode: the RK4 step with the controller in the RHS", "s", 0.0, 1e-4, lo_open=True),
    ] = 1e-4
    use_motor_torque_limits: Annotated[bool, Key("clamp each joint's torque at its motor's peak")] = False
    clean_step: CleanStep = field(default_factory=CleanStep)
    hold_s: Annotated[
        float,
        Key("the static hold run (CHOSEN: 3 s; the last 2 s are judged)", "s", 2.5, 60.0, source="CHOSEN"),
    ] = 3.0
    quantize: Annotated[bool, Key("sampled mode: replies quantized as the motors' MIT-mode encoding")] = True
    continuous_coarsen: Annotated[
        int,
        Key(
            "continuous mode: steps of this many continuous_dt away from reversals",
            lo=1,
            hi=8,
            expect="a whole number 1..8",
        ),
    ] = 2
    late_replies: Annotated[
        float,
        Key(
            "sampled mode: each joint's reply is a period late with this probability (issue 26); the"
            " cycle then runs as the daemon runs it (predicted within controller.predict_missing, else zero"
            " torque: daemon/loop.py)",
            "",
            0.0,
            1.0,
        ),
    ] = 0.0
    late_in_row: Annotated[
        int,
        Key(
            "sampled mode: at most this many late replies in a row for one joint, 0 for no bound (the daemon"
            " FAULTs at safety.max_missed_replies in a row, which this simulator does not model)",
            "",
            0,
            1_000_000,
            expect="a whole number >= 0",
        ),
    ] = 0
    seed: Annotated[int, Key("the late replies' random seed", "", 0, 2**32 - 1)] = 0

    def scenario(self) -> Scenario:
        return Scenario(
            duration=self.duration,
            q0=self.q0,
            trajectory=self.trajectory.sinusoid(),
            step_time=self.disturbance_step.time,
            step_torque=self.disturbance_step.torque,
            plant_rate_hz=self.plant_rate_hz,
            continuous_dt=self.continuous_dt,
            use_motor_torque_limits=self.use_motor_torque_limits,
            clean_step_time=self.clean_step.time,
            clean_step_torque=self.clean_step.torque,
            hold_s=self.hold_s,
            quantize=self.quantize,
            continuous_coarsen=self.continuous_coarsen,
            late_replies=self.late_replies,
            late_in_row=self.late_in_row,
            seed=self.seed,
        )


@dataclass(frozen=True, slots=True)
class SimSetup:
    name: str
    arm: ArmParams  # the configured arm: the true plant, and (scaled by hbar) the controller's model
    controller: ControllerConfig
    scenario: Scenario
    motors: tuple[MotorModel, MotorModel, MotorModel]
    plant_override: ArmParams | None = None  # a plant that differs from the model (sweeps: payload)

    @property
    def plant(self) -> ArmParams:
        return self.plant_override or self.arm


def parse_scenario(d: Any, path: str = "scenario") -> Scenario:
    return load(ScenarioConfig, d, path).scenario()


def load_setup(name_or_path: str, mode: str = "sampled") -> SimSetup:
    """The setup for a mode. ``continuous`` applies the config's ``continuous_overrides`` (the paper's
    Table 2 gains, where they differ from the 1 kHz ones) on top of ``controller``."""
    path = resolve_config(name_or_path)
    d = load_yaml(path)
    hbar = parse_hbar(d.get("model_error"))
    ctrl_d = d.get("controller")
    over = d.get("continuous_overrides")
    if over is not None:
        if not isinstance(over, dict):
            raise ConfigError("continuous_overrides", f"expected a mapping, got {over!r:.60}")
        if mode == "continuous":
            ctrl_d = deep_merge(ctrl_d or {}, over)
    path_name = "controller" if mode != "continuous" or over is None else "controller+continuous_overrides"
    ctrl = parse_controller(ctrl_d, path_name, hbar=hbar)
    return SimSetup(
        name=path.stem,
        arm=parse_arm(d.get("arm")),
        controller=ctrl,
        scenario=parse_scenario(d.get("scenario")),
        motors=tuple(j.motor for j in parse_joints(d.get("joints"))),
    )
