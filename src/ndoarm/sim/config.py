"""The ``sim:`` and ``bus:`` sections of a config, for ndo-simarm (and ndod's embedded arm): each key once,
as a field with its unit and bounds (config/schema.py). Errors name the key path."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from ndoarm.bus_config import BusConfig
from ndoarm.config import FieldError, Key, Pair, load
from ndoarm.control.model import Vec3

PACES = ("realtime", "lockstep")
DISTURBANCE_KINDS = ("step", "sine", "impulse")  # and "contact", injected at run time (sim/inject.py)
MAX_TIME_S = 1e6  # CHOSEN: an event time or duration beyond ~11 days of simulated time is a typo
MAX_TORQUE = 1000.0  # N m, CHOSEN: far above any joint motor's peak torque

_JOINT = Key("the joint: 0 (yaw), 1 (shoulder) or 2 (elbow)", lo=0, hi=2, expect="a joint index 0, 1 or 2")
_TIME = Key(f"simulated time of the event (bound {MAX_TIME_S:g} s: CHOSEN)", "s", 0.0, MAX_TIME_S)


@dataclass(frozen=True, slots=True)
class Disturbance:
    """External joint torque (N m, joint side): a step from ``time``, a sine, or a rectangular impulse
    of ``duration`` from ``time``."""

    kind: Annotated[
        str, Key("step and sine: from time on; impulse: for duration from time", choices=DISTURBANCE_KINDS)
    ]
    joint: Annotated[int, _JOINT]
    torque: Annotated[
        float,
        Key(
            f"step / impulse height, sine amplitude (bound {MAX_TORQUE:g}: CHOSEN)",
            "N m",
            -MAX_TORQUE,
            MAX_TORQUE,
            source="CHOSEN",
        ),
    ]
    time: Annotated[float, Key("when it starts", "s", 0.0, MAX_TIME_S)] = 0.0
    duration: Annotated[
        float, Key("an impulse's length (an impulse needs one > 0)", "s", 0.0, MAX_TIME_S)
    ] = 0.0
    frequency_hz: Annotated[
        float,
        Key(
            "a sine's frequency (a sine needs one > 0; bound 10 kHz: CHOSEN, the lowest plant rate)",
            "Hz",
            0.0,
            1e4,
            source="CHOSEN",
        ),
    ] = 0.0
    phase: Annotated[
        float, Key("a sine's phase (bound one turn either way: CHOSEN)", "rad", -2 * math.pi, 2 * math.pi)
    ] = 0.0

    def __post_init__(self) -> None:
        if self.kind == "impulse" and not self.duration > 0.0:
            raise FieldError("duration", f"an impulse needs a duration > 0 (s), got {self.duration:g}")
        if self.kind == "sine" and not self.frequency_hz > 0.0:
            raise FieldError("frequency_hz", f"a sine needs a frequency_hz > 0, got {self.frequency_hz:g}")


@dataclass(frozen=True, slots=True)
class JointEvent:
    """From ``time`` on (silent: the joint neither receives nor answers; malformed: at ``time`` one reply
    is replaced by a 3-byte frame)."""

    joint: Annotated[int, _JOINT]
    time: Annotated[float, _TIME] = 0.0


@dataclass(frozen=True, slots=True)
class DropBurst:
    """At ``time``, the joint's next ``count`` replies are dropped."""

    joint: Annotated[int, _JOINT]
    time: Annotated[float, _TIME] = 0.0
    count: Annotated[int, Key("replies dropped (bound 1e6: CHOSEN)", "replies", 1, 1_000_000)] = 1


@dataclass(frozen=True, slots=True)
class ErrorEvent:
    """From ``time`` on the joint reports ``code`` and produces no torque."""

    joint: Annotated[int, _JOINT]
    time: Annotated[float, _TIME] = 0.0
    code: Annotated[int, Key("the error code reported", lo=1, hi=15, expect="an error code 1..15")] = 1


@dataclass(frozen=True, slots=True)
class PowerCut:
    """Every motor off from ``time`` for ``duration``, then a cold start. Iterates as (time, duration)."""

    time: Annotated[float, _TIME]
    duration: Annotated[float, Key("how long the power is off", "s", 0.0, MAX_TIME_S, lo_open=True)]

    def __iter__(self) -> Iterator[float]:
        return iter((self.time, self.duration))


@dataclass(frozen=True, slots=True)
class FaultConfig:
    drop_probability: Annotated[
        Vec3, Key("each reply dropped with this probability, per joint", "", 0.0, 1.0)
    ] = (0.0, 0.0, 0.0)
    drop_bursts: Annotated[tuple[DropBurst, ...], Key("bursts of dropped replies")] = ()
    reply_delay_s: Annotated[float, Key("every reply sent this late", "s", 0.0, 1.0)] = 0.0
    silent: Annotated[tuple[JointEvent, ...], Key("from time on the joint neither receives nor answers")] = ()
    errors: Annotated[
        tuple[ErrorEvent, ...], Key("from time on the joint reports code and produces no torque")
    ] = ()
    malformed: Annotated[tuple[JointEvent, ...], Key("at time, one reply is replaced by a 3-byte frame")] = ()
    power_cuts: Annotated[
        tuple[PowerCut, ...], Key("(time, duration): every motor off, then a cold start")
    ] = ()  # in code also (time, duration) pairs: the users iterate each as one


@dataclass(frozen=True, slots=True)
class SimConfig:
    pace: Annotated[
        str, Key("realtime: on the wall clock; lockstep: one period per host cycle", choices=PACES)
    ] = "lockstep"
    period_s: Annotated[float, Key("the simulated arm's period", "s", 1e-5, 0.1)] = 1e-3
    plant_rate_hz: Annotated[
        float,
        Key(
            "the plant's step rate (CHOSEN: 2 kHz, the offline sampled mode's, its metrics held within 1 %"
            " of 10 kHz: docs/controller.md 3.1); a motor's kp / kd or a near stop take 10 kHz",
            "Hz",
            1000.0,
            1e6,
            source="CHOSEN",
        ),
    ] = 2000.0
    command_timeout_s: Annotated[
        float,
        Key(
            "a motor without a command this long stops (bound 10 s: CHOSEN)", "s", 0.0, 10.0, source="CHOSEN"
        ),
    ] = 0.05
    q0: Annotated[
        Vec3,
        Key(
            "the initial (true) joint angles (bound one turn either way: CHOSEN)",
            "rad",
            -2 * math.pi,
            2 * math.pi,
            source="CHOSEN",
        ),
    ] = (0.0, 0.0, 0.0)
    temperature: Annotated[float, Key("the motors' reported temperature", "degC", -40.0, 200.0)] = 30.0
    disturbances: Annotated[tuple[Disturbance, ...], Key("external joint torques")] = ()
    faults: FaultConfig = field(default_factory=FaultConfig)
    seed: Annotated[
        int, Key("the random generator's seed (drops, random power-up turns)", "", 0, 2**32 - 1)
    ] = 0
    lockstep_idle_advance_s: Annotated[
        float | None,
        Key(
            "lockstep: after this long without any frame (wall clock), advance on our own (CHOSEN: 1 s, far"
            " above a live host's cycle even in an emulated guest; bound 3600 s: CHOSEN); null = never",
            "s",
            0.01,
            3600.0,
            source="CHOSEN",
        ),
    ] = 1.0
    power_up_turns: Annotated[
        tuple[int, int, int] | Literal["random"] | None,
        Key(
            "each motor's single-turn encoder after power-up: its reply is the true angle minus"
            " k * 2 pi / GR; null = k = 0 (the true angle), random = k drawn from the seed in -3..3 (again"
            " after a power cut)",
            "turns",
            -8,
            8,
            expect="3 integers -8..8 (turns of the rotor encoder) or random",
        ),
    ] = None
    hard_stops: Annotated[
        tuple[Pair | None, Pair | None, Pair | None] | None,
        Key(
            "mechanical stops per joint, [min, max] of the true joint angle: stiff springs beyond them;"
            " null for a joint: none (-inf, inf); null: none",
            "rad",
            inf=True,
            expect="3 [min, max] pairs (null for none)",
        ),
    ] = None
    inject_id: Annotated[
        int | None,
        Key(
            "frames on this extended id inject faults at once (sim/inject.py); null = ignored",
            lo=0x800,
            hi=0x1FFFFFFF,
            expect="an extended CAN id 0x800..0x1fffffff",
        ),
    ] = None
    embedded: Annotated[bool, Key("read by ndod: run the simulated arm inside the daemon's process")] = False

    def __post_init__(self) -> None:
        if self.hard_stops is not None:
            stops = tuple((-math.inf, math.inf) if s is None else s for s in self.hard_stops)
            for i, (lo, hi) in enumerate(stops):
                if not lo < hi:
                    raise FieldError(f"hard_stops[{i}]", f"expected min < max, got [{lo:g}, {hi:g}]")
            object.__setattr__(self, "hard_stops", stops)


def parse_bus(d: Any, path: str = "bus") -> BusConfig:
    return load(BusConfig, d, path)


def parse_sim(d: Any, path: str = "sim") -> SimConfig:
    return load(SimConfig, d, path)


__all__ = [
    "BusConfig",
    "Disturbance",
    "DropBurst",
    "ErrorEvent",
    "FaultConfig",
    "JointEvent",
    "PowerCut",
    "SimConfig",
    "parse_bus",
    "parse_sim",
]
