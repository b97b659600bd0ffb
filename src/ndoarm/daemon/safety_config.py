"""The ``safety:`` section of a config: the limits and watchdog settings the loop's checks apply
(daemon/safety.py), each key once with its unit, bound and default, and its defaults from the motors."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Annotated, Any

from ndoarm.config import ConfigError, FieldError, Key, Pair, Vec3, load

PEAK = "the motors' peak torque (motor/table.py) through the joint's gear ratio"
TEMPS = "the motor table's (motor/table.py), inf where a motor has no sensor"
Limits = Annotated[Pair, Key("a joint's [min, max]", "rad", -12.5, 12.5, expect="[min, max] (rad)")]
V_MAX = 100.0  # rad/s: CHOSEN bound on every speed (FAST)
FAST = f"bound CHOSEN: {V_MAX:g} rad/s, twice the widest speed an MIT reply carries (AK80-9: 50)"
MIT_LIMITS = "outside -> FAULT (homed joints); bound: the widest angle of an MIT-mode reply, 12.5 rad"
TURN = 2.0 * math.pi  # rad: CHOSEN bound on an error limit
ONE_TURN = "bound CHOSEN: one turn, beyond which the check checks nothing"


def _gt0(why: str, unit: str, hi: float | None = None, **kw: Any) -> Key:
    return Key(why, unit, 0.0, hi, lo_open=True, **kw)


def _temp(why: str) -> Key:
    return Key(why + "; inf: no sensor", "degC", 0.0, inf=True, default_note=TEMPS)


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    torque_limit: Annotated[
        Vec3, _gt0("the clamp on every torque sent; at most the motor's peak", "N m", default_note=PEAK)
    ]
    position_limits: Annotated[
        tuple[Limits, Limits, Limits],
        Key(MIT_LIMITS, "rad", -12.5, 12.5, expect="3 [min, max] pairs (rad), one per joint"),
    ] = ((-math.pi, math.pi),) * 3
    velocity_limit: Annotated[
        Vec3, _gt0(f"|qd| beyond this -> FAULT; the governor's (CHOSEN); {FAST}", "rad/s", V_MAX)
    ] = (10.0, 10.0, 10.0)
    acceleration_limit: Annotated[
        Vec3,
        _gt0(
            "every reference's (the governor), CHOSEN; bound CHOSEN: 2x feedback_accel_limit", "rad/s^2", 1e4
        ),
    ] = (50.0, 50.0, 50.0)
    jerk_limit: Annotated[
        Vec3,
        _gt0(
            "every reference's (the governor), CHOSEN: the acceleration limit reached in 10 ms; above every"
            " shipped trajectory's jerk",
            "rad/s^3",
            1e6,
        ),
    ] = (5000.0, 5000.0, 5000.0)
    limit_margin: Annotated[
        float,
        Key(
            "the governed range lies this far inside the position limits, room for the arm's tracking error"
            " behind a reference that brakes at the edge (CHOSEN: ~10x the tracking error of a stop at the"
            " acceleration limit on the platform)",
            "rad",
            0.0,
            0.5,
        ),
    ] = 0.02
    approach_margin: Annotated[
        float,
        Key(
            "the approach move stays within the box of start and target plus this (CHOSEN: room for the"
            " run-up to a trajectory that starts moving, 0.75 rad for the paper's 1 rad/s at 1 rad/s^2; an"
            " approach to a sample at rest never leaves its box)",
            "rad",
            0.0,
            3.0,
        ),
    ] = 0.8
    max_missed_replies: Annotated[
        int, Key("this many cycles in a row without a reply on any joint -> FAULT", "cycles", 1, 100)
    ] = 3
    max_reply_age_s: Annotated[
        float,
        _gt0("wall-clock bound in clock pacing (CHOSEN: ~2x the motor timeout; bound CHOSEN: 20x)", "s", 2.0),
    ] = 0.1
    tracking_error_limit: Annotated[
        float,
        _gt0(f"|q - q_ref| beyond this while RUNNING / STOPPING -> FAULT (CHOSEN); {ONE_TURN}", "rad", TURN),
    ] = 0.3
    approach_speed: Annotated[
        float, _gt0(f"peak speed of the approach move (CHOSEN); {FAST}", "rad/s", V_MAX)
    ] = 0.5
    stop_time_s: Annotated[
        float, Key("duration of the smooth stop (CHOSEN; bound CHOSEN: 10 s is no stop)", "s", 0.01, 10.0)
    ] = 0.5
    torque_margin: Annotated[
        float, _gt0("trajectory validation: the model torque must fit this share of the limit", "", 1.0)
    ] = 0.8
    feedback_accel_limit: Annotated[
        Vec3,
        _gt0(
            "a of the consistency of consecutive replies (docs/safety.md): |dqd| <= a dt + tol_v, |dq| <="
            " max|qd| dt + a dt^2/2 + tol_q (CHOSEN: ~3x a torque-limited joint; bound CHOSEN: 20x that)",
            "rad/s^2",
            1e5,
        ),
    ] = (5000.0, 5000.0, 5000.0)
    feedback_velocity_tolerance: Annotated[
        float,
        Key(
            f"tol_v of that check (CHOSEN: a motor's velocity noise; bound CHOSEN: {V_MAX:g})",
            "rad/s",
            0,
            V_MAX,
        ),
    ] = 0.5
    feedback_position_tolerance: Annotated[
        float,
        Key(
            "tol_q of that check (CHOSEN: >> a 16-bit position LSB via the gear; bound CHOSEN: 1 rad)",
            "rad",
            0,
            1,
        ),
    ] = 0.01
    hold_error_limit: Annotated[
        float, _gt0(f"|q - q_hold| beyond this while HOLDing -> FAULT (CHOSEN); {ONE_TURN}", "rad", TURN)
    ] = 0.2
    max_saturated_s: Annotated[
        float, _gt0("a joint at its torque limit this long -> FAULT (CHOSEN; bound CHOSEN: 60 s)", "s", 60.0)
    ] = 0.25
    temperature_warning_c: Annotated[
        Vec3, _temp("the reported temperature warns at or above this (a warning, nothing stops)")
    ] = (math.inf, math.inf, math.inf)
    temperature_fault_c: Annotated[
        Vec3, _temp("the reported temperature FAULTs at or above this, before the firmware trips")
    ] = (math.inf, math.inf, math.inf)
    # each joint's reply variant (motor/faults.py): from the joints' motors, not a key
    fault_variants: tuple[str, str, str] = field(default=("", "", ""), metadata={"config": False})

    def __post_init__(self) -> None:
        for i, (lo, hi) in enumerate(self.position_limits):
            if not lo < hi:
                raise FieldError(f"position_limits[{i}]", f"expected min < max, got [{lo:g}, {hi:g}]")
            if hi - lo <= 2 * self.limit_margin:
                raise FieldError(
                    f"position_limits[{i}]",
                    f"[{lo:g}, {hi:g}] leaves no room inside limit_margin {self.limit_margin:g} rad at both"
                    " ends",
                )


def with_motor_defaults(d: Any, torque: Vec3, temperatures: tuple[Vec3, Vec3]) -> Any:
    """The section with the defaults its motors give: the torque limit (their peak through the gear),
    the warning and fault temperatures (the motor table's)."""
    if not (isinstance(d, dict) or d is None):
        return d  # the schema refuses it, naming the section
    d = dict(d or {})
    d.setdefault("torque_limit", list(torque))
    d.setdefault("temperature_warning_c", list(temperatures[0]))
    d.setdefault("temperature_fault_c", list(temperatures[1]))
    return d


def parse_safety(
    d: Any,
    default_torque: Vec3,
    path: str = "safety",
    *,
    default_temperatures: tuple[Vec3, Vec3] = ((math.inf,) * 3, (math.inf,) * 3),  # type: ignore[assignment]
    fault_variants: tuple[str, str, str] = ("", "", ""),
) -> SafetyConfig:
    """The section against the schema, its defaults from the motors (peak torque, temperatures) and the
    torque limit within the motors' peak; ConfigError naming the key otherwise."""
    c = load(SafetyConfig, with_motor_defaults(d, default_torque, default_temperatures), path)
    for i, (t, dft) in enumerate(zip(c.torque_limit, default_torque, strict=True)):
        if t > dft:
            raise ConfigError(
                f"{path}.torque_limit[{i}]", f"{t:g} N m exceeds the motor's peak torque {dft:g} N m"
            )
    return replace(c, fault_variants=fault_variants)
