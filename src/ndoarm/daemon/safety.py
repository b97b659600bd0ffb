"""Safety: limits, the feedback watchdog, the fault latch and the state machine (pure: no IO, no clock).

States: IDLE (motors disabled, replies read) -> HOLD (enabled, tracking the position captured at enable)
-> RUNNING (tracking a trajectory, entered through an approach move) -> STOPPING (smooth stop) -> HOLD;
any failed check -> FAULT (zero torque at once, then exit motor mode), latched until an explicit reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import IntEnum
from typing import Annotated, Any

from ndoarm.config import ConfigError, FieldError, Key, Pair, Vec3, load
from ndoarm.motor.faults import fault_name


class State(IntEnum):
    IDLE = 0
    HOLD = 1
    RUNNING = 2
    STOPPING = 3
    FAULT = 4
    HOMING = 5  # enabled, a guided move to a mechanical stop (daemon/homing.py)
    STREAMING = 6  # enabled, following a client's setpoints (daemon/streaming.py)


ACTIVE = (State.HOLD, State.RUNNING, State.STOPPING, State.HOMING, State.STREAMING)  # motors enabled
TRACKING = (State.RUNNING, State.STOPPING, State.STREAMING)  # tracking_error_limit applies (else hold's)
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


@dataclass(slots=True)
class SafetyCounters:
    clamped: list[int] = field(default_factory=lambda: [0, 0, 0])
    faults: int = 0
    stale_cycles: int = 0  # active cycles sent as zero torque: some joint's reply was not fresh
    contacts: int = 0  # contacts the detector reported (docs/controller.md 8j)


def _finite3(v: Vec3) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


class Safety:
    """Per-cycle checks and the torque clamp. ``check`` returns a fault reason or None; ``clamp`` limits
    a torque vector (counting clamps); the state machine itself lives in the daemon, which calls these."""

    def __init__(self, cfg: SafetyConfig, period: float = 1e-3) -> None:
        self.cfg = cfg
        self.counters = SafetyCounters()
        self.saturated = [0, 0, 0]  # consecutive cycles each joint's torque was clamped
        self.max_saturated_cycles = max(1, round(cfg.max_saturated_s / period))

    def check_feedback(
        self,
        q: Vec3,
        qd: Vec3,
        ages: list[int],
        wall_ages: list[float] | None,
        faults: list[int],
        enabled: list[bool | None],
        active: bool,
        temperature: list[float] | None = None,
        homed: list[bool] | None = None,
    ) -> str | None:
        """``homed``: position limits are checked on homed joints only (an unhomed angle means nothing;
        the guided homing move bounds its own travel)."""
        c = self.cfg
        if min(ages) >= c.max_missed_replies:  # all at once: the motors' power, not one motor or cable
            return (
                f"reply_timeout: no motor answers (every one silent for {min(ages)} cycles: power cut? the"
                " usual e-stop); once they answer again: reset, then enable"
            )
        for i in range(3):
            if ages[i] >= c.max_missed_replies:
                lim = c.max_missed_replies
                return f"reply_timeout: joint {i} missed {ages[i]} replies in a row (limit {lim})"
            if wall_ages is not None and wall_ages[i] > c.max_reply_age_s:
                return (
                    f"reply_timeout: joint {i} last reply {wall_ages[i] * 1e3:.1f} ms ago"
                    f" (limit {c.max_reply_age_s * 1e3:g} ms)"
                )
            if faults[i]:
                return f"motor_fault: joint {i} reports code {faults[i]:#x} ({self.fault_name(i, faults[i])})"
            if temperature is not None and temperature[i] >= c.temperature_fault_c[i]:
                return (
                    f"over_temperature: joint {i} at {temperature[i]:.0f} degC (limit"
                    f" {c.temperature_fault_c[i]:g} degC: stopping before the motor's firmware trips)"
                )
            if active and enabled[i] is False:
                return f"motor_disabled: joint {i} reports it left motor mode"
        if not (_finite3(q) and _finite3(qd)):
            return f"nonfinite_feedback: q={q}, qd={qd}"
        for i in range(3):
            lo, hi = c.position_limits[i]
            if not lo <= q[i] <= hi and (homed is None or homed[i]):
                return f"position_limit: joint {i} at {q[i]:.4f} rad outside [{lo:g}, {hi:g}]"
            if abs(qd[i]) > c.velocity_limit[i]:
                return f"velocity_limit: joint {i} at {qd[i]:.3f} rad/s (limit {c.velocity_limit[i]:g})"
        return None

    def check_command(self, q: Vec3, ref_q: Vec3, tau: Vec3, tracking: bool) -> str | None:
        """``tracking``: a state of TRACKING (tracking_error_limit); else HOLD, HOMING (hold_error_limit)."""
        if not _finite3(tau):
            return f"nonfinite_torque: {tau}"
        if not _finite3(ref_q):
            return f"nonfinite_reference: {ref_q}"
        lim = self.cfg.tracking_error_limit if tracking else self.cfg.hold_error_limit
        what = "tracking_error" if tracking else "hold_error"
        for i in range(3):
            if abs(q[i] - ref_q[i]) > lim:
                return f"{what}: joint {i} off by {q[i] - ref_q[i]:+.4f} rad (limit {lim:g})"
        return None

    def clamp(self, tau: Vec3) -> Vec3:
        """Limit the torque (counting clamps and how long each joint has sat at its limit)."""
        lim = self.cfg.torque_limit
        out = [tau[0], tau[1], tau[2]]
        for i in range(3):
            if out[i] > lim[i]:
                out[i] = lim[i]
            elif out[i] < -lim[i]:
                out[i] = -lim[i]
            else:
                self.saturated[i] = 0
                continue
            self.counters.clamped[i] += 1
            self.saturated[i] += 1
        return (out[0], out[1], out[2])

    def check_saturation(self) -> str | None:
        """A joint held at its torque limit for longer than ``max_saturated_s``: it cannot follow."""
        n = self.max_saturated_cycles
        for i in range(3):
            if self.saturated[i] > n:
                return (
                    f"torque_saturated: joint {i} at its {self.cfg.torque_limit[i]:g} N m limit for"
                    f" {self.saturated[i]} cycles (limit {self.cfg.max_saturated_s:g} s)"
                )
        return None

    def fault_name(self, joint: int, code: int) -> str:
        return fault_name(self.cfg.fault_variants[joint], code)

    def temperature_warnings(self, temperature: list[float]) -> tuple[int, ...]:
        """The joints at or above their warning temperature."""
        w = self.cfg.temperature_warning_c
        return tuple(i for i in range(3) if temperature[i] >= w[i])

    def reset_saturation(self) -> None:
        self.saturated = [0, 0, 0]

    def check_enable(
        self,
        q: Vec3,
        ages: list[int],
        faults: list[int],
        have_reply: list[bool],
        temperature: list[float] | None = None,
        homed: list[bool] | None = None,
    ) -> str | None:
        """Refuse to enable when a joint is silent, outside its limits, too hot or reports an error
        (``homed``: the limits of unhomed joints are not checked; homing's own move needs that)."""
        for i in range(3):
            if temperature is not None and temperature[i] >= self.cfg.temperature_fault_c[i]:
                lim = self.cfg.temperature_fault_c[i]
                return f"joint {i} at {temperature[i]:.0f} degC (limit {lim:g} degC): let it cool"
            if not have_reply[i] or ages[i] > self.cfg.max_missed_replies:
                return f"joint {i} is silent (no recent reply)"
            if faults[i]:
                return f"joint {i} reports fault code {faults[i]:#x} ({self.fault_name(i, faults[i])})"
            lo, hi = self.cfg.position_limits[i]
            if not math.isfinite(q[i]):
                return f"joint {i} reports a non-finite angle {q[i]}"
            if not lo <= q[i] <= hi and (homed is None or homed[i]):
                return f"joint {i} at {q[i]:.4f} rad is outside [{lo:g}, {hi:g}]"
        return None
