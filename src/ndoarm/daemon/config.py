"""ndod's configuration: one file (with ``extends:``) to the frozen DaemonConfig; each section is parsed
by the module that owns it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ndoarm.config import ConfigError, check_keys, choice, load_yaml, number, resolve_config, section
from ndoarm.control.gains import ControllerConfig, parse_controller
from ndoarm.control.model import ArmParams
from ndoarm.control.observer import eigenvalue_range
from ndoarm.control.params import parse_arm, parse_hbar
from ndoarm.daemon.homing_config import HomingConfig, parse_homing
from ndoarm.daemon.safety import SafetyConfig, parse_safety
from ndoarm.daemon.streaming import StreamingConfig, parse_streaming
from ndoarm.daemon.timing import TimingConfig, parse_timing
from ndoarm.motor import JointMap, check_bus_load, parse_joints
from ndoarm.sim.config import BusConfig, SimConfig, parse_bus, parse_sim
from ndoarm.telemetry.live import PlotJugglerConfig, parse_live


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


END_POLICIES = ("stop", "refuse")


@dataclass(frozen=True, slots=True)
class TrajectoriesConfig:
    paper_duration_s: float = 10.0  # the built-in paper trajectory's length
    end: str = "stop"  # a trajectory that ends moving: append a smooth stop, or refuse it


def parse_trajectories(d: Any, path: str = "trajectories") -> TrajectoriesConfig:
    d = section(d, path, required=False)
    check_keys(d, path, {"paper_duration_s", "end"})
    return TrajectoriesConfig(
        paper_duration_s=number(d, "paper_duration_s", path, 10.0, lo=0.1, hi=3600.0),
        end=choice(d, "end", path, END_POLICIES, "stop"),
    )


def load_config(name_or_path: str | Path) -> DaemonConfig:
    path = resolve_config(str(name_or_path))
    d = load_yaml(path)
    hbar = parse_hbar(d.get("model_error"))
    ctrl = parse_controller(d.get("controller"), hbar=hbar)
    arm = parse_arm(d.get("arm"))
    joints = parse_joints(d.get("joints"))
    bus = parse_bus(d.get("bus"))
    check_bus_load(joints, ctrl.rate_hz, bus.bitrate)
    peak = (joints[0].motor.peak_torque, joints[1].motor.peak_torque, joints[2].motor.peak_torque)
    # the motor's peak torque is on its output; the joint sees it through the gear ratio
    peak = tuple(p * j.gear_ratio for p, j in zip(peak, joints, strict=True))
    temps = tuple(
        tuple(
            math.inf if x is None else x for x in (j.motor.temperature_warning_c, j.motor.temperature_fault_c)
        )
        for j in joints
    )
    safety = parse_safety(
        d.get("safety"),
        peak,  # type: ignore[arg-type]
        default_temperatures=(tuple(t[0] for t in temps), tuple(t[1] for t in temps)),  # type: ignore[arg-type]
        fault_variants=(joints[0].motor.reply, joints[1].motor.reply, joints[2].motor.reply),
    )
    ctrl = replace(
        ctrl,
        torque_limit=tuple(min(a, b) for a, b in zip(ctrl.torque_limit, safety.torque_limit, strict=True)),
    )
    tel = section(d.get("telemetry"), "telemetry", required=False)
    check_keys(tel, "telemetry", {"ring_size", "live"})
    ring = tel.get("ring_size", 1 << 16)
    if isinstance(ring, bool) or not isinstance(ring, int) or not 1000 <= ring <= 1 << 22:
        raise ConfigError("telemetry.ring_size", f"expected an integer 1000..4194304, got {ring!r}")
    sim_d = d.get("sim")
    embedded = isinstance(sim_d, dict) and bool(sim_d.get("embedded"))
    sim = parse_sim(sim_d) if embedded else None
    if isinstance(sim_d, dict) and not isinstance(sim_d.get("embedded", False), bool):
        raise ConfigError("sim.embedded", f"expected true or false, got {sim_d['embedded']!r}")
    ev = eigenvalue_range(arm.scaled(hbar), ctrl.observer.gain, ctrl.observer.structure, n=100)
    return DaemonConfig(
        path=path,
        arm=arm,
        controller=ctrl,
        joints=joints,
        bus=bus,
        timing=parse_timing(d.get("timing")),
        safety=safety,
        ring_size=ring,
        trajectories=parse_trajectories(d.get("trajectories")),
        sim=sim,
        observer_eigenvalues=ev,
        homing=parse_homing(d.get("homing"), joints, safety.torque_limit),
        live=parse_live(tel.get("live")),
        streaming=parse_streaming(d.get("streaming")),
    )
