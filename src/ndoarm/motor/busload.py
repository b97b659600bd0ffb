"""Bus-load arithmetic: worst-case frame lengths with bit stuffing, and the check that refuses a
configuration over the bus's capacity. Pure."""

from __future__ import annotations

from dataclasses import dataclass

from ndoarm.config import ConfigError
from ndoarm.motor.joints import JointMap
from ndoarm.motor.table import reply_length


def frame_bits_worst_case(data_bytes: int, extended: bool = False) -> int:
    """Worst-case length in bits of a classical CAN data frame including bit stuffing and the
    3-bit interframe space (Davis, Burns, Bril, Lukkien 2007: 8n + 47 + floor((34 + 8n - 1)/4) for an
    11-bit id; 8n + 67 + floor((54 + 8n - 1)/4) for a 29-bit id)."""
    if not 0 <= data_bytes <= 8:
        raise ValueError(f"a classical CAN frame carries 0..8 bytes, got {data_bytes}")
    n8 = 8 * data_bytes
    if extended:
        return n8 + 67 + (54 + n8 - 1) // 4
    return n8 + 47 + (34 + n8 - 1) // 4


@dataclass(frozen=True, slots=True)
class BusLoad:
    frames_per_period: int
    bits_per_period: int
    period_s: float
    bitrate: float

    @property
    def fraction(self) -> float:
        return self.bits_per_period / (self.bitrate * self.period_s)


def bus_load(joints: tuple[JointMap, ...], rate_hz: float, bitrate: float) -> BusLoad:
    """One command and one reply per joint per control period, worst-case stuffing."""
    bits = sum(frame_bits_worst_case(8) + frame_bits_worst_case(reply_length(j.motor)) for j in joints)
    return BusLoad(2 * len(joints), bits, 1.0 / rate_hz, bitrate)


def check_bus_load(
    joints: tuple[JointMap, ...], rate_hz: float, bitrate: float, max_fraction: float = 0.9, path: str = "bus"
) -> BusLoad:
    """Refuse a configuration whose worst-case load exceeds ``max_fraction`` of the bitrate (CHOSEN
    default 0.9: room for error frames and retransmissions)."""
    load = bus_load(joints, rate_hz, bitrate)
    if load.fraction > max_fraction:
        raise ConfigError(
            f"{path}.bitrate",
            f"{load.frames_per_period} frames of {load.bits_per_period} worst-case bits every "
            f"{load.period_s * 1e3:g} ms need {load.fraction:.0%} of {bitrate / 1e3:g} kbit/s "
            f"(limit {max_fraction:.0%}); raise the bitrate or lower controller.rate_hz",
        )
    return load
