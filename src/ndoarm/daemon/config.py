"""ndod's configuration: one file (with ``extends:``) to the frozen DaemonConfig; each section is checked
against its schema by the module that owns it (``telemetry`` and ``trajectories`` here); the defaults
one section takes from another (``with_defaults``) and the checks across sections are here."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any

from ndoarm.config import ConfigError, Key, load, load_yaml, resolve_config
from ndoarm.control.bounds import check_torque
from ndoarm.control.gains import ControllerConfig, parse_controller
from ndoarm.control.model import ArmParams
from ndoarm.control.observer import eigenvalue_range
from ndoarm.control.params import parse_arm, parse_hbar
from ndoarm.daemon.homing_config import HomingConfig, parse_homing, with_torque_defaults
from ndoarm.daemon.safety_config import SafetyConfig, parse_safety, with_motor_defaults
from ndoarm.daemon.streaming import StreamingConfig, parse_streaming
from ndoarm.daemon.timing import TimingConfig, parse_timing
from ndoarm.motor import JointMap, check_bus_load, parse_joints
from ndoarm.ros2.config import Ros2Config, parse_ros2
from ndoarm.sim.config import BusConfig, SimConfig, parse_bus, parse_sim
from ndoarm.telemetry.foxglove import FoxgloveConfig, parse_foxglove
from ndoarm.telemetry.live import LiveConfig, PlotJugglerConfig


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    path: Path
    arm: ArmParams
    controller: ControllerConfig
    joints: tuple[JointMap, JointMap, JointMap]
    bus: BusConfig
    timing: TimingConfig
    safety: SafetyConfig
    ring_size: int
    trajectories: TrajectoriesConfig
    sim: SimConfig | None  # the embedded simulated arm (configs/sim.yaml), None on a real bus
    observer_eigenvalues: tuple[float, float, float]
    homing: HomingConfig = field(default_factory=HomingConfig)
    live: PlotJugglerConfig | None = None  # telemetry.live.plotjuggler: a UDP JSON stream, opt-in
    streaming: StreamingConfig = field(default_factory=StreamingConfig)
    ros2: Ros2Config | None = None  # ros2: ndod on a ROS 2 system's DDS, opt-in (ros2/)
    foxglove: FoxgloveConfig | None = None  # foxglove: the arm live in Foxglove, opt-in


END_POLICIES = ("stop", "refuse")


@dataclass(frozen=True, slots=True)
class TrajectoriesConfig:
    paper_duration_s: Annotated[float, Key("the built-in paper trajectory's length", "s", 0.1, 3600.0)] = 10.0
    end: Annotated[
        str, Key("a trajectory that ends moving: append a smooth stop, or refuse it", choices=END_POLICIES)
    ] = "stop"


@dataclass(frozen=True, slots=True)
class TelemetryConfig:
    ring_size: Annotated[
        int,
        Key(
            "rows of telemetry the loop keeps for record and the live streams (2^16: 65 s at 1 kHz)",
            "rows",
            1000,
            1 << 22,
        ),
    ] = 1 << 16
    live: LiveConfig = field(default_factory=LiveConfig)


def motor_limits(joints: tuple[JointMap, ...]) -> tuple[list[float], list[float], list[float]]:
    """(peak torque at the joint, warning and fault temperatures) per joint, from the motor table: the
    defaults of safety.torque_limit and its temperature limits (inf: no sensor)."""
    peak = [j.motor.peak_torque * j.gear_ratio for j in joints]  # the motor's peak, through the gear
    warn = [
        math.inf if j.motor.temperature_warning_c is None else j.motor.temperature_warning_c for j in joints
    ]
    fault = [math.inf if j.motor.temperature_fault_c is None else j.motor.temperature_fault_c for j in joints]
    return peak, warn, fault


def with_defaults(raw: dict[str, Any], joints: tuple[JointMap, ...] | None) -> dict[str, Any]:
    """``raw`` with the defaults that come from other sections filled in where they are not given, by
    the sections' owners: the safety's from the joints' motors, a homing joint's torque from the
    safety's torque limit (as ``load_config`` reads them)."""
    d = copy.deepcopy(raw)
    if joints is None:
        return d
    peak, warn, fault = motor_limits(joints)
    t = (warn[0], warn[1], warn[2]), (fault[0], fault[1], fault[2])
    d["safety"] = with_motor_defaults(d.get("safety"), (peak[0], peak[1], peak[2]), t)
    limit = d["safety"].get("torque_limit", peak) if isinstance(d["safety"], dict) else peak
    if isinstance(limit, int | float) and not isinstance(limit, bool):
        limit = [limit] * len(joints)
    if d.get("homing") is not None:
        d["homing"] = with_torque_defaults(d["homing"], tuple(limit) if isinstance(limit, list) else ())
    return d


def load_config(name_or_path: str | Path) -> DaemonConfig:
    """ndod's config: each section it reads against the schema (ndoarm/schema.py is the whole file's:
    ``ndoctl config check`` checks scenario and continuous_overrides too), the defaults that come from
    other sections filled in by their owners (parse_safety: the motors'; parse_homing: the torque
    limit; ``with_defaults`` does the same for check and show), then the checks across sections (the
    bus load, the torque bounds against the limit that acts, the safety's and the controller's)."""
    path = resolve_config(str(name_or_path))
    raw = load_yaml(path)
    hbar = parse_hbar(raw.get("model_error"))
    ctrl = parse_controller(raw.get("controller"), hbar=hbar)
    arm = parse_arm(raw.get("arm"))
    joints = parse_joints(raw.get("joints"))
    bus = parse_bus(raw.get("bus"))
    check_bus_load(joints, ctrl.rate_hz, bus.bitrate)
    peak, warn, fault = motor_limits(joints)
    safety = parse_safety(
        raw.get("safety"),
        (peak[0], peak[1], peak[2]),
        default_temperatures=((warn[0], warn[1], warn[2]), (fault[0], fault[1], fault[2])),
        fault_variants=(joints[0].motor.reply, joints[1].motor.reply, joints[2].motor.reply),
    )
    lim = tuple(min(a, b) for a, b in zip(ctrl.torque_limit, safety.torque_limit, strict=True))
    ctrl = replace(ctrl, torque_limit=lim)
    check_torque(ctrl, (lim[0], lim[1], lim[2]))  # the gains against the limit that will act (bounds.py)
    tel = load(TelemetryConfig, raw.get("telemetry"), "telemetry")
    sim = parse_sim(raw.get("sim")) if raw.get("sim") is not None else None
    try:
        ev = eigenvalue_range(arm.scaled(hbar), ctrl.observer.gain, ctrl.observer.structure, n=100)
    except (ValueError, ArithmeticError) as exc:  # numpy's LinAlgError is a ValueError
        raise ConfigError(
            "arm", f"the model's mass matrix cannot be inverted with hbar {hbar:g} ({exc})"
        ) from None
    return DaemonConfig(
        path=path,
        arm=arm,
        controller=ctrl,
        joints=joints,
        bus=bus,
        timing=parse_timing(raw.get("timing")),
        safety=safety,
        ring_size=tel.ring_size,
        trajectories=load(TrajectoriesConfig, raw.get("trajectories"), "trajectories"),
        sim=sim if sim is not None and sim.embedded else None,
        observer_eigenvalues=ev,
        homing=parse_homing(raw.get("homing"), joints, safety.torque_limit),
        live=tel.live.plotjuggler,
        streaming=parse_streaming(raw.get("streaming")),
        ros2=parse_ros2(raw.get("ros2")),
        foxglove=parse_foxglove(raw.get("foxglove")),
    )
