"""Safety: limits, the feedback watchdog, the fault latch and the state machine (pure: no IO, no clock).

States: IDLE (motors disabled, replies read) -> HOLD (enabled, tracking the position captured at enable)
-> RUNNING (tracking a trajectory, entered through an approach move) -> STOPPING (smooth stop) -> HOLD;
any failed check -> FAULT (zero torque at once, then exit motor mode), latched until an explicit reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

from ndoarm.config import ConfigError, as_number, check_keys, number, section, vec3
from ndoarm.control.model import Vec3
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


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    torque_limit: Vec3  # N m per joint (default: the motors' peak torque)
    position_limits: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    velocity_limit: Vec3 = (10.0, 10.0, 10.0)  # rad/s, CHOSEN
    acceleration_limit: Vec3 = (50.0, 50.0, 50.0)  # rad/s^2 (every reference: the governor), CHOSEN
    jerk_limit: Vec3 = (5000.0, 5000.0, 5000.0)  # rad/s^3 (every reference: the governor), CHOSEN: the
    # acceleration limit reached in 10 ms; above every shipped trajectory's jerk
    limit_margin: float = 0.02  # rad: the governed range lies this far inside the position limits, room
    # for the arm's tracking error behind a reference that brakes at the edge (CHOSEN: ~10x the tracking
    # error of a stop at the acceleration limit on the platform)
    approach_margin: float = 0.8  # rad: the approach move stays within the box of start and target plus
    # this (CHOSEN: room for the run-up to a trajectory that starts moving, 0.75 rad for the paper's
    # 1 rad/s at 1 rad/s^2; an approach to a sample at rest never leaves its box)
    max_missed_replies: int = 3  # this many cycles in a row without a reply on any joint -> FAULT
    max_reply_age_s: float = 0.1  # wall-clock bound in clock pacing (CHOSEN: ~2x the motor timeout)
    tracking_error_limit: float = 0.3  # rad, while RUNNING / STOPPING (CHOSEN)
    approach_speed: float = 0.5  # rad/s: peak speed of the approach move (CHOSEN)
    stop_time_s: float = 0.5  # duration of the smooth stop (CHOSEN)
    torque_margin: float = 0.8  # trajectory validation: the model torque must fit this share of the limit
    # consistency of consecutive replies (docs/safety.md): |dqd| <= a*dt + tol_v,
    # |dq| <= max|qd|*dt + a*dt^2/2 + tol_q
    feedback_accel_limit: Vec3 = (5000.0, 5000.0, 5000.0)  # rad/s^2, CHOSEN: ~3x a torque-limited joint
    feedback_velocity_tolerance: float = 0.5  # rad/s, CHOSEN: velocity noise of a real motor's reply
    feedback_position_tolerance: float = 0.01  # rad, CHOSEN: >> one 16-bit position LSB through the gear
    hold_error_limit: float = 0.2  # rad, |q - q_hold| while HOLDing (CHOSEN)
    max_saturated_s: float = 0.25  # a joint may sit at its torque limit this long, then FAULT (CHOSEN)
    # the motors' reported temperature: a warning, and a FAULT before the firmware trips (defaults: the
    # motor table's; inf = no sensor)
    temperature_warning_c: Vec3 = (math.inf, math.inf, math.inf)
    temperature_fault_c: Vec3 = (math.inf, math.inf, math.inf)
    fault_variants: tuple[str, str, str] = ("", "", "")  # each joint's reply variant (motor/faults.py)


def parse_safety(
    d: Any,
    default_torque: Vec3,
    path: str = "safety",
    *,
    default_temperatures: tuple[Vec3, Vec3] = ((math.inf,) * 3, (math.inf,) * 3),  # type: ignore[assignment]
    fault_variants: tuple[str, str, str] = ("", "", ""),
) -> SafetyConfig:
    d = section(d, path, required=False)
    check_keys(
        d,
        path,
        {
            "torque_limit",
            "position_limits",
            "velocity_limit",
            "acceleration_limit",
            "jerk_limit",
            "limit_margin",
            "approach_margin",
            "max_missed_replies",
            "max_reply_age_s",
            "tracking_error_limit",
            "approach_speed",
            "stop_time_s",
            "torque_margin",
            "feedback_accel_limit",
            "feedback_velocity_tolerance",
            "feedback_position_tolerance",
            "hold_error_limit",
            "max_saturated_s",
            "temperature_warning_c",
            "temperature_fault_c",
        },
    )
    tl = vec3(d, "torque_limit", path, default_torque, lo=0.0, lo_open=True)
    for i, (t, dft) in enumerate(zip(tl, default_torque, strict=True)):
        if t > dft:
            raise ConfigError(
                f"{path}.torque_limit[{i}]", f"{t:g} N m exceeds the motor's peak torque {dft:g} N m"
            )
    pl = d.get("position_limits", [[-math.pi, math.pi]] * 3)
    if not isinstance(pl, list) or len(pl) != 3:
        raise ConfigError(f"{path}.position_limits", f"expected 3 [min, max] pairs, got {pl!r:.60}")
    lims = []
    for i, pair in enumerate(pl):
        p = f"{path}.position_limits[{i}]"
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            raise ConfigError(p, f"expected [min, max], got {pair!r}")
        lo, hi = as_number(pair[0], f"{p}[0]"), as_number(pair[1], f"{p}[1]")
        if not lo < hi:
            raise ConfigError(p, f"expected min < max, got [{lo:g}, {hi:g}]")
        lims.append((lo, hi))
    mm = d.get("max_missed_replies", 3)
    if isinstance(mm, bool) or not isinstance(mm, int) or not 1 <= mm <= 100:
        raise ConfigError(f"{path}.max_missed_replies", f"expected an integer 1..100, got {mm!r}")
    margin = number(d, "limit_margin", path, 0.02, lo=0.0, hi=0.5)
    for i, (lo, hi) in enumerate(lims):
        if hi - lo <= 2 * margin:
            raise ConfigError(
                f"{path}.position_limits[{i}]",
                f"[{lo:g}, {hi:g}] leaves no room inside limit_margin {margin:g} rad at both ends",
            )
    return SafetyConfig(
        torque_limit=tl,
        position_limits=(lims[0], lims[1], lims[2]),
        velocity_limit=vec3(d, "velocity_limit", path, (10.0, 10.0, 10.0), lo=0.0, lo_open=True),
        acceleration_limit=vec3(d, "acceleration_limit", path, (50.0, 50.0, 50.0), lo=0.0, lo_open=True),
        jerk_limit=vec3(d, "jerk_limit", path, (5000.0, 5000.0, 5000.0), lo=0.0, lo_open=True, hi=1e6),
        limit_margin=margin,
        approach_margin=number(d, "approach_margin", path, 0.8, lo=0.0, hi=3.0),
        max_missed_replies=mm,
        max_reply_age_s=number(d, "max_reply_age_s", path, 0.1, lo=0.0, lo_open=True),
        tracking_error_limit=number(d, "tracking_error_limit", path, 0.3, lo=0.0, lo_open=True),
        approach_speed=number(d, "approach_speed", path, 0.5, lo=0.0, lo_open=True),
        stop_time_s=number(d, "stop_time_s", path, 0.5, lo=0.01),
        torque_margin=number(d, "torque_margin", path, 0.8, lo=0.0, lo_open=True, hi=1.0),
        feedback_accel_limit=vec3(
            d, "feedback_accel_limit", path, (5000.0, 5000.0, 5000.0), lo=0.0, lo_open=True
        ),
        feedback_velocity_tolerance=number(d, "feedback_velocity_tolerance", path, 0.5, lo=0.0),
        feedback_position_tolerance=number(d, "feedback_position_tolerance", path, 0.01, lo=0.0),
        hold_error_limit=number(d, "hold_error_limit", path, 0.2, lo=0.0, lo_open=True),
        max_saturated_s=number(d, "max_saturated_s", path, 0.25, lo=0.0, lo_open=True),
        temperature_warning_c=vec3(
            d, "temperature_warning_c", path, default_temperatures[0], lo=0.0, allow_inf=True
        ),
        temperature_fault_c=vec3(
            d, "temperature_fault_c", path, default_temperatures[1], lo=0.0, allow_inf=True
        ),
        fault_variants=fault_variants,
    )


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
        """``tracking``: RUNNING / STOPPING (tracking_error_limit); else HOLD (hold_error_limit)."""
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
