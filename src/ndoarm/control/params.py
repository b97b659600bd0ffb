"""The ``arm`` (the true plant's parameters) and ``model_error`` (hbar) config sections. ``ArmSection`` is
the section as written (friction nested, a free note); ``ArmSection.params()`` is the ArmParams the loop
and the plant use."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Annotated, Any

from ndoarm.config import ConfigError, Key, Vec3, load, load_yaml
from ndoarm.control.compliant import from_mode
from ndoarm.control.model import ArmParams

MAX_MASS_KG = 1000.0  # CHOSEN: far above any tabletop arm; a larger number is a typo (grams, a unit slip)
MAX_LENGTH_M = 10.0  # CHOSEN
MAX_INERTIA = 100.0  # kg m^2, CHOSEN: a 1000 kg point mass at 0.3 m
MAX_FRICTION = 1000.0  # CHOSEN: far above any joint's friction (the motors deliver tens of N m)


@dataclass(frozen=True, slots=True)
class ArmFriction:
    """The true plant's joint friction (section 2.3): part of the disturbance D, not of the model."""

    viscous: Annotated[
        Vec3,
        Key(
            f"viscous friction eta_f per joint (bound {MAX_FRICTION:g}: CHOSEN)",
            "N m s/rad",
            0.0,
            MAX_FRICTION,
        ),
    ] = (0.0, 0.0, 0.0)
    coulomb: Annotated[
        Vec3,
        Key(f"Coulomb friction mu_f per joint (bound {MAX_FRICTION:g}: CHOSEN)", "N m", 0.0, MAX_FRICTION),
    ] = (0.0, 0.0, 0.0)
    static_ratio: Annotated[
        Vec3,
        Key(
            "static friction F_s / coulomb per joint (eq. 2.3b; 1: none above Coulomb; bound 1..3:"
            " CHOSEN, twice the 1.5 of the robustness range)",
            "",
            1.0,
            3.0,
            source="CHOSEN",
        ),
    ] = (1.0, 1.0, 1.0)
    stribeck_velocity: Annotated[
        Vec3,
        Key(
            "v_s: the velocity over which F_s falls to coulomb (eq. 2.3b; CHOSEN 0.02; bound 1e-4..10:"
            " CHOSEN)",
            "rad/s",
            1e-4,
            10.0,
            source="CHOSEN",
        ),
    ] = (0.02, 0.02, 0.02)


MAX_RIPPLE_CYCLES = 10_000.0  # CHOSEN: periods per joint revolution (a 21-pole-pair motor behind 9:1
# with its 6th harmonic is 1134)


@dataclass(frozen=True, slots=True)
class ArmRipple:
    """The true plant's position-dependent torque ripple (eq. 2.3c: cogging and the motor's ripple)."""

    amplitude: Annotated[
        Vec3,
        Key(f"A_j per joint (0: none; bound {MAX_FRICTION:g}: CHOSEN)", "N m", 0.0, MAX_FRICTION),
    ] = (0.0, 0.0, 0.0)
    cycles: Annotated[
        Vec3,
        Key(
            "n_j: its periods per joint revolution (a motor's pole pairs x its gear ratio for the"
            f" fundamental; bound {MAX_RIPPLE_CYCLES:g}: CHOSEN)",
            "1/rev",
            0.0,
            MAX_RIPPLE_CYCLES,
            source="CHOSEN",
        ),
    ] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ArmCompliance:
    """The true plant's compliant joints (eq. 2.3d: a two-mass joint, the gear between rotor and link)."""

    frequency_hz: Annotated[
        Vec3,
        Key(
            "the gear's mode per joint (0: rigid; its stiffness from the two-mass resonance at q = 0 with"
            " the joint's rotor_inertia, which must then be > 0; bound 5000: CHOSEN)",
            "Hz",
            0.0,
            5000.0,
            source="CHOSEN",
        ),
    ] = (0.0, 0.0, 0.0)
    damping_ratio: Annotated[
        Vec3,
        Key("the mode's damping ratio per joint (bound 0..2: CHOSEN)", "", 0.0, 2.0, source="CHOSEN"),
    ] = (0.0, 0.0, 0.0)
    backlash: Annotated[
        Vec3,
        Key(
            "the gear's play per joint (eq. 2.3e; its teeth touch beyond +-half of it, with the mode's"
            " stiffness: frequency_hz must then be > 0; bound 0.1: CHOSEN, 6 degrees)",
            "rad",
            0.0,
            0.1,
            source="CHOSEN",
        ),
    ] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class ArmSection:
    """The ``arm`` section: the true plant's physical parameters (control/model.py ArmParams)."""

    link_masses: Annotated[
        Vec3,
        Key(
            f"m1 (the column: enters only through yaw_inertia), m2, m3 (bound {MAX_MASS_KG:g} kg: CHOSEN)",
            "kg",
            0.0,
            MAX_MASS_KG,
            source="CHOSEN",
        ),
    ]
    link_lengths: Annotated[
        Vec3,
        Key(
            "l1 (unused by the dynamics with a vertical yaw axis), l2, l3"
            f" (bound {MAX_LENGTH_M:g} m: CHOSEN)",
            "m",
            0.0,
            MAX_LENGTH_M,
            source="CHOSEN",
        ),
    ]
    yaw_inertia: Annotated[
        float,
        Key(
            f"I1: link 1 (and what turns with it) about the yaw axis (bound {MAX_INERTIA:g}: CHOSEN)",
            "kg m^2",
            0.0,
            MAX_INERTIA,
            source="CHOSEN",
        ),
    ]
    gravity: Annotated[
        float,
        Key(
            "the gravitational acceleration (bound 0..30: CHOSEN, three times the Earth's)",
            "m/s^2",
            0.0,
            30.0,
            source="CHOSEN",
        ),
    ] = 9.8
    rotor_inertia: Annotated[
        Vec3,
        Key(
            "reflected armature inertia per joint, added to diag(M) (CHOSEN: the standard armature model;"
            f" bound {MAX_INERTIA:g}: CHOSEN)",
            "kg m^2",
            0.0,
            MAX_INERTIA,
            source="CHOSEN",
        ),
    ] = (0.0, 0.0, 0.0)
    friction: ArmFriction = field(default_factory=ArmFriction)
    ripple: ArmRipple = field(default_factory=ArmRipple)
    compliance: ArmCompliance = field(default_factory=ArmCompliance)
    payload_mass: Annotated[
        float,
        Key(
            f"point mass at the tip of link 3 (CHOSEN model of a payload; bound {MAX_MASS_KG:g} kg: CHOSEN)",
            "kg",
            0.0,
            MAX_MASS_KG,
            source="CHOSEN",
        ),
    ] = 0.0
    note: Annotated[str, Key("free text: where the numbers come from")] = ""

    def __post_init__(self) -> None:
        self.params()  # ArmParams' own checks across keys (M11, M33 not singular): ConfigError at the section

    def params(self) -> ArmParams:
        p = self._rigid()
        c = self.compliance
        for j in (0, 1, 2):
            if c.backlash[j] > 0.0 and c.frequency_hz[j] <= 0.0:
                raise ConfigError(
                    f"arm.compliance.backlash[{j}]",
                    "play needs the gear's stiffness: arm.compliance.frequency_hz > 0 for it (eq. 2.3e)",
                )
        if not any(c.frequency_hz):
            return p
        for j in (0, 1, 2):
            if c.frequency_hz[j] > 0.0 and self.rotor_inertia[j] <= 0.0:
                raise ConfigError(
                    f"arm.compliance.frequency_hz[{j}]",
                    "a compliant joint needs its rotor on the motor side: arm.rotor_inertia > 0 (eq. 2.3d)",
                )
        k, b = from_mode(p, c.frequency_hz, c.damping_ratio)
        return replace(p, stiffness=k, gear_damping=b, backlash=c.backlash)

    def _rigid(self) -> ArmParams:
        return ArmParams(
            link_masses=self.link_masses,
            link_lengths=self.link_lengths,
            yaw_inertia=self.yaw_inertia,
            gravity=self.gravity,
            rotor_inertia=self.rotor_inertia,
            viscous=self.friction.viscous,
            coulomb=self.friction.coulomb,
            payload_mass=self.payload_mass,
            static_ratio=self.friction.static_ratio,
            stribeck_velocity=self.friction.stribeck_velocity,
            ripple=self.ripple.amplitude,
            ripple_cycles=self.ripple.cycles,
        )


@dataclass(frozen=True, slots=True)
class ModelErrorSection:
    """The ``model_error`` section: the controller's model is hbar times the true plant (eq. 2)."""

    hbar: Annotated[
        float,
        Key(
            "M0 = hbar M, C0 = hbar C, G0 = hbar G (eq. 2); FOUND: 0.98; bound CHOSEN: a model within 10x",
            "",
            0.1,
            2.0,
        ),
    ] = 0.98
    note: Annotated[str, Key("free text")] = ""


def parse_arm(d: Any, path: str = "arm") -> ArmParams:
    return load(ArmSection, d, path).params()


def parse_hbar(d: Any, path: str = "model_error") -> float:
    return load(ModelErrorSection, d, path).hbar


def load_arm(path: str) -> ArmParams:
    """Read the `arm:` section of a YAML config into ArmParams (errors name the key path)."""
    return parse_arm(load_yaml(path).get("arm"), "arm")


__all__ = [
    "ArmCompliance",
    "ArmFriction",
    "ArmRipple",
    "ArmSection",
    "ModelErrorSection",
    "load_arm",
    "parse_arm",
    "parse_hbar",
]
