"""The offline simulator's set-up: a scenario (duration, sampling, quantization, the step) and a config
file's arm, nominal model, controller and motors."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ndoarm.config import (
    ConfigError,
    check_keys,
    choice,
    deep_merge,
    flag,
    load_yaml,
    number,
    resolve_config,
    section,
    vec3,
)
from ndoarm.control.gains import ControllerConfig, parse_controller
from ndoarm.control.model import ArmParams, Vec3
from ndoarm.control.params import parse_arm, parse_hbar
from ndoarm.motor.joints import parse_joints
from ndoarm.motor.table import MotorModel
from ndoarm.trajectory import Sinusoid

MODES = ("continuous", "sampled")


@dataclass(frozen=True, slots=True)
class Scenario:
    duration: float
    q0: Vec3
    trajectory: Sinusoid
    step_time: float
    step_torque: Vec3
    plant_rate_hz: float
    continuous_dt: float
    use_motor_torque_limits: bool
    clean_step_time: float = 3.0  # CHOSEN: mid-motion (qd_d = cos 3 = -0.99), far from any reversal
    clean_step_torque: Vec3 = (0.0, 0.0, 0.0)  # the known external step (N m); zero: no clean-step run
    hold_s: float = 3.0  # CHOSEN: the static hold run (the last 2 s are judged)
    quantize: bool = True  # sampled mode: replies quantized as the motors' MIT-mode encoding
    continuous_coarsen: int = 2  # continuous mode: steps of this many continuous_dt away from reversals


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
    d = section(d, path)
    check_keys(
        d,
        path,
        {
            "duration",
            "q0",
            "trajectory",
            "disturbance_step",
            "plant_rate_hz",
            "continuous_dt",
            "use_motor_torque_limits",
            "clean_step",
            "hold_s",
            "quantize",
            "continuous_coarsen",
        },
    )
    tp = f"{path}.trajectory"
    tr = section(d.get("trajectory"), tp)
    check_keys(tr, tp, {"kind", "amplitude", "omega", "phase", "offset"})
    choice(tr, "kind", tp, ("sinusoid",), "sinusoid")
    traj = Sinusoid(
        amplitude=vec3(tr, "amplitude", tp, (1.0, 1.0, 1.0)),
        omega=vec3(tr, "omega", tp, (1.0, 1.0, 1.0), lo=0.0),
        phase=vec3(tr, "phase", tp, (0.0, 0.0, 0.0)),
        offset=vec3(tr, "offset", tp, (0.0, 0.0, 0.0)),
    )
    sp = f"{path}.disturbance_step"
    st = section(d.get("disturbance_step"), sp, required=False)
    check_keys(st, sp, {"time", "torque"})
    quant = flag(d, "quantize", path, True)
    use_lim = flag(d, "use_motor_torque_limits", path, False)
    dt = number(d, "continuous_dt", path, 1e-4, lo=0.0, lo_open=True, hi=1e-4)
    cp = f"{path}.clean_step"
    cs = section(d.get("clean_step"), cp, required=False)
    check_keys(cs, cp, {"time", "torque"})
    return Scenario(
        duration=number(d, "duration", path, 10.0, lo=0.5, hi=3600.0),
        q0=vec3(d, "q0", path, (0.0, 0.0, 0.0)),
        trajectory=traj,
        step_time=number(st, "time", sp, 1.57, lo=0.0),
        step_torque=vec3(st, "torque", sp, (0.0, 0.0, 0.0)),
        plant_rate_hz=number(d, "plant_rate_hz", path, 10000.0, lo=1000.0),
        continuous_dt=dt,
        use_motor_torque_limits=use_lim,
        clean_step_time=number(cs, "time", cp, 3.0, lo=1.0),
        clean_step_torque=vec3(cs, "torque", cp, (0.0, 0.0, 0.0)),
        hold_s=number(d, "hold_s", path, 3.0, lo=2.5, hi=60.0),
        quantize=quant,
        continuous_coarsen=_coarsen(d, path),
    )


def _coarsen(d: Any, path: str) -> int:
    v = d.get("continuous_coarsen", 2)
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 8:
        raise ConfigError(f"{path}.continuous_coarsen", f"expected a whole number 1..8, got {v!r}")
    return v


def load_setup(name_or_path: str, mode: str = "sampled") -> SimSetup:
    """The setup for a mode. ``continuous`` applies the config's ``continuous_overrides`` (the paper's
    Table 2 gains, where they differ from the 1 kHz ones) on top of ``controller``."""
    path = resolve_config(name_or_path)
    d = load_yaml(path)
    hbar = parse_hbar(d.get("model_error"))
    ctrl_d = d.get("controller")
    over = d.get("continuous_overrides")
    if over is not None:
        section(over, "continuous_overrides")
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
