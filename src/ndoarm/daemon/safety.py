"""Safety: limits, the feedback watchdog, the fault latch and the state machine (pure: no IO, no clock).

States: IDLE (motors disabled, replies read) -> HOLD (enabled, tracking the position captured at enable)
-> RUNNING (tracking a trajectory, entered through an approach move) -> STOPPING (smooth stop) -> HOLD;
any failed check -> FAULT (zero torque at once, then exit motor mode), latched until an explicit reset.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from math import isfinite

from ndoarm.config import Vec3
from ndoarm.daemon.safety_config import SafetyConfig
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


@dataclass(slots=True)
class SafetyCounters:
    clamped: list[int] = field(default_factory=lambda: [0, 0, 0])
    faults: int = 0
    stale_cycles: int = 0  # active cycles sent as zero torque: some joint's reply was not fresh
    predicted_cycles: int = 0  # active cycles run on a missing reply predicted by the model (8n)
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
        if self._clear(q, qd, ages, wall_ages, faults, enabled, active, temperature, homed):
            return None  # the usual cycle: every check passes (the loop below names the first that fails)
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

    def _clear(
        self,
        q: Vec3,
        qd: Vec3,
        ages: list[int],
        wall_ages: list[float] | None,
        faults: list[int],
        enabled: list[bool | None],
        active: bool,
        temperature: list[float] | None,
        homed: list[bool] | None,
    ) -> bool:
        """check_feedback's checks, all passing, as one expression per joint (each the negation of the
        loop's, NaN included: a NaN age or temperature passes there as here)."""
        c = self.cfg
        m, lims, vl = c.max_missed_replies, c.position_limits, c.velocity_limit
        for i in (0, 1, 2):
            qi, vi = q[i], qd[i]
            lo, hi = lims[i]
            if not (
                ages[i] < m
                and (wall_ages is None or not wall_ages[i] > c.max_reply_age_s)
                and not faults[i]
                and (temperature is None or not temperature[i] >= c.temperature_fault_c[i])
                and not (active and enabled[i] is False)
                and isfinite(qi)
                and isfinite(vi)
                and (lo <= qi <= hi or (homed is not None and not homed[i]))
                and not abs(vi) > vl[i]
            ):
                return False
        return True

    def check_command(self, q: Vec3, ref_q: Vec3, tau: Vec3, tracking: bool) -> str | None:
        """``tracking``: a state of TRACKING (tracking_error_limit); else HOLD, HOMING (hold_error_limit)."""
        lim = self.cfg.tracking_error_limit if tracking else self.cfg.hold_error_limit
        t0, t1, t2 = tau
        r0, r1, r2 = ref_q
        if (  # the usual cycle, in one expression (the checks below name the first that fails)
            isfinite(t0)
            and isfinite(t1)
            and isfinite(t2)
            and isfinite(r0)
            and isfinite(r1)
            and isfinite(r2)
            and abs(q[0] - r0) <= lim
            and abs(q[1] - r1) <= lim
            and abs(q[2] - r2) <= lim
        ):
            return None
        if not _finite3(tau):
            return f"nonfinite_torque: {tau}"
        if not _finite3(ref_q):
            return f"nonfinite_reference: {ref_q}"
        what = "tracking_error" if tracking else "hold_error"
        for i in range(3):
            if abs(q[i] - ref_q[i]) > lim:
                return f"{what}: joint {i} off by {q[i] - ref_q[i]:+.4f} rad (limit {lim:g})"
        return None

    def clamp(self, tau: Vec3) -> Vec3:
        """Limit the torque (counting clamps and how long each joint has sat at its limit)."""
        l0, l1, l2 = self.cfg.torque_limit
        t0, t1, t2 = tau
        sat = self.saturated
        if -l0 <= t0 <= l0 and -l1 <= t1 <= l1 and -l2 <= t2 <= l2:  # the usual cycle (NaN: below)
            sat[0] = sat[1] = sat[2] = 0
            return (t0, t1, t2)
        lim = (l0, l1, l2)
        out = [t0, t1, t2]
        for i in range(3):
            if out[i] > lim[i]:
                out[i] = lim[i]
            elif out[i] < -lim[i]:
                out[i] = -lim[i]
            else:
                sat[i] = 0
                continue
            self.counters.clamped[i] += 1
            sat[i] += 1
        return (out[0], out[1], out[2])

    def check_saturation(self) -> str | None:
        """A joint held at its torque limit for longer than ``max_saturated_s``: it cannot follow."""
        n, sat = self.max_saturated_cycles, self.saturated
        if sat[0] <= n and sat[1] <= n and sat[2] <= n:
            return None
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
