"""The ``arm`` (the true plant's parameters) and ``model_error`` (hbar) config sections."""

from __future__ import annotations

from typing import Any

from ndoarm.config import ConfigError, check_keys, load_yaml, number, section, vec3
from ndoarm.control.model import ArmParams


def parse_arm(d: Any, path: str = "arm") -> ArmParams:
    d = section(d, path)
    check_keys(
        d,
        path,
        {
            "link_masses",
            "link_lengths",
            "yaw_inertia",
            "gravity",
            "rotor_inertia",
            "friction",
            "payload_mass",
            "note",
        },
    )
    fr = section(d.get("friction"), f"{path}.friction", required=False)
    check_keys(fr, f"{path}.friction", {"viscous", "coulomb"})
    try:
        return ArmParams(
            link_masses=vec3(d, "link_masses", path, lo=0.0),
            link_lengths=vec3(d, "link_lengths", path, lo=0.0),
            yaw_inertia=number(d, "yaw_inertia", path, lo=0.0),
            gravity=number(d, "gravity", path, 9.8),
            rotor_inertia=vec3(d, "rotor_inertia", path, (0.0, 0.0, 0.0), lo=0.0),
            viscous=vec3(fr, "viscous", f"{path}.friction", (0.0, 0.0, 0.0), lo=0.0),
            coulomb=vec3(fr, "coulomb", f"{path}.friction", (0.0, 0.0, 0.0), lo=0.0),
            payload_mass=number(d, "payload_mass", path, 0.0, lo=0.0),
        )
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(path, str(exc)) from exc


def parse_hbar(d: Any, path: str = "model_error") -> float:
    d = section(d, path, required=False)
    check_keys(d, path, {"hbar", "note"})
    return number(d, "hbar", path, 0.98, lo=0.0, lo_open=True, hi=2.0)


def load_arm(path: str) -> ArmParams:
    """Read the `arm:` section of a YAML config into ArmParams (errors name the key path)."""
    return parse_arm(load_yaml(path).get("arm"), "arm")
