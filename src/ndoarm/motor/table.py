"""Motor models as data (like openarm_can's limit table): MIT-mode field ranges, reply variant and the
physical limits of each joint-motor class. The DBC files in dbc/ are generated from this table.

Field ranges are those of the MIT-mode frame (the firmware's P_MAX / V_MAX / KP / KD / T_MAX); the
``peak_torque`` is what the motor can really deliver, the default safety clamp.
"""

from __future__ import annotations

from dataclasses import dataclass

REPLY_VARIANTS = ("katz6", "cubemars8", "damiao8")


@dataclass(frozen=True, slots=True)
class Range:
    lo: float
    hi: float
    bits: int

    @property
    def lsb(self) -> float:
        """One step of the encoding: span / (2^bits - 1)."""
        return (self.hi - self.lo) / ((1 << self.bits) - 1)

    def to_uint(self, x: float) -> int:
        """Clamp to the range, then round to nearest (our convention; the Katz firmware truncates)."""
        top = (1 << self.bits) - 1
        if not x > self.lo:  # also maps NaN to lo
            return 0
        if x >= self.hi:
            return top
        return int((x - self.lo) / (self.hi - self.lo) * top + 0.5)

    def from_uint(self, u: int) -> float:
        return self.lo + u * (self.hi - self.lo) / ((1 << self.bits) - 1)

    def quantize(self, x: float) -> float:
        return self.from_uint(self.to_uint(x))


@dataclass(frozen=True, slots=True)
class MotorModel:
    name: str
    description: str
    position: Range  # rad (output shaft)
    velocity: Range  # rad/s
    kp: Range  # N m / rad
    kd: Range  # N m s / rad
    torque: Range  # N m
    reply: str  # one of REPLY_VARIANTS
    peak_torque: float  # N m, what the motor can deliver (<= torque range)
    gear_ratio: float  # internal reduction (informational; MIT position is output-side)
    rotor_inertia: float  # kg m^2 reflected to the output (CHOSEN figures, informational)
    # the temperature in the reply: warn at, and FAULT at (before the firmware trips); None = no sensor
    temperature_warning_c: float | None = None
    temperature_fault_c: float | None = None
    pole_pairs: int = 0  # the rotor's pole pairs (published; 0: unknown): its torque ripple's periods (2.3c)


def _mit(p: float, v: float, kp: float, kd: float, t: float) -> dict[str, Range]:
    return {
        "position": Range(-p, p, 16),
        "velocity": Range(-v, v, 12),
        "kp": Range(0.0, kp, 12),
        "kd": Range(0.0, kd, 12),
        "torque": Range(-t, t, 12),
    }


MOTORS: dict[str, MotorModel] = {
    m.name: m
    for m in (
        MotorModel(
            name="ak80-9",
            description="CubeMars AK80-9, MIT mode, V1/V2 firmware 8-byte reply (temperature, error code)",
            **_mit(12.5, 50.0, 500.0, 5.0, 18.0),
            reply="cubemars8",
            peak_torque=18.0,
            gear_ratio=9.0,
            rotor_inertia=4.9e-3,
            pole_pairs=21,
            temperature_warning_c=65.0,  # CHOSEN: winding temperature reported in byte 6
            temperature_fault_c=80.0,  # CHOSEN: below the firmware's own over-temperature trip
        ),
        MotorModel(
            name="ak80-9-katz",
            description="AK80-9-class motor on Ben Katz's mini-cheetah firmware, 6-byte reply",
            **_mit(12.5, 50.0, 500.0, 5.0, 18.0),
            reply="katz6",
            peak_torque=18.0,
            gear_ratio=9.0,
            rotor_inertia=4.9e-3,
            pole_pairs=21,
        ),
        MotorModel(
            name="dm-j4310",
            description="Damiao DM-J4310-2EC, MIT mode (default PMAX/VMAX/TMAX), 8-byte reply with status",
            **_mit(12.5, 30.0, 500.0, 5.0, 10.0),
            reply="damiao8",
            peak_torque=7.0,
            gear_ratio=10.0,
            rotor_inertia=2.5e-3,
            pole_pairs=14,
            temperature_warning_c=65.0,  # CHOSEN: rotor (coil) temperature, byte 7
            temperature_fault_c=80.0,  # CHOSEN: before the firmware's coil over-temperature (0xC)
        ),
    )
}


def motor(name: str) -> MotorModel:
    try:
        return MOTORS[name]
    except KeyError:
        raise KeyError(f"unknown motor model {name!r}; known: {', '.join(MOTORS)}") from None


def reply_length(m: MotorModel) -> int:
    """Bytes in the model's reply frame."""
    return 6 if m.reply == "katz6" else 8
