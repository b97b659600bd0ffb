"""Homing: each joint's calibration (the offset added to its replied angle), whether it holds in the
current motor power cycle, the band solution, and the guided move to a mechanical stop (pure: the loop
passes replies and cycle numbers in; dates come from the caller).

A joint is homed once its offset is known in the current motor power cycle; a power cycle (a reply gap
of ``power_cycle_gap_cycles``, a position jump the consistency check refuses, a Damiao motor reporting
it left motor mode while enabled) unhomes every joint that is not ``absolute``. Stored calibrations are
reused only where they stay valid: an absolute joint's offset as is, a band joint's offset modulo its
encoder period (the band picks the period); a stop or manual joint is homed again every power cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ndoarm.control.controllers import RefSample
from ndoarm.control.model import Vec3
from ndoarm.daemon.homing_config import HomingConfig, JointHoming

REUSABLE_FROM = ("stop", "manual")  # a calibration made this way carries a sub-period offset worth keeping
LIMIT_MARGIN = 0.02  # rad: a stop joint backs off at least this far inside its position limits (CHOSEN)


class HomingError(Exception):
    """A joint cannot be homed as configured (the message says which and why)."""


@dataclass(slots=True)
class JointCal:
    offset: float = 0.0  # rad added to the replied joint angle
    homed: bool = False
    by: str = ""  # how: absolute, band, stop, manual (+ "stored" when a stored offset was reused)
    at: str = ""  # when (ISO date, from the caller)


def band_offset(q_raw: float, base: float, band: tuple[float, float], period: float) -> float:
    """The offset base + n * period that puts q_raw + offset inside band, for the unique such n."""
    lo, hi = band
    n_lo = math.ceil((lo - q_raw - base) / period - 1e-12)
    n_hi = math.floor((hi - q_raw - base) / period + 1e-12)
    if n_hi < n_lo:
        raise HomingError(
            f"no angle {q_raw + base:+.4f} + n * {period:.4f} rad lies in the band [{lo:g}, {hi:g}]"
            " (the joint is outside its configured travel, or the band is wrong)"
        )
    if n_hi > n_lo:
        raise HomingError(
            f"{n_hi - n_lo + 1} angles {q_raw + base:+.4f} + n * {period:.4f} rad lie in the band"
            f" [{lo:g}, {hi:g}]: it must be narrower than one period"
        )
    return base + n_lo * period


class Calibration:
    """The three joints' calibrations and the power-cycle detection."""

    def __init__(self, cfg: HomingConfig, periods: Vec3, stored: list[dict] | None = None) -> None:
        self.cfg = cfg
        self.periods = periods
        self.joints = [JointCal(), JointCal(), JointCal()]
        self.stored = stored or [{}, {}, {}]
        self.version = 0  # bumped on every change (the service process persists on a new version)
        self.events: list[str] = []  # why joints were unhomed, newest last (status, log)
        self.all_absolute = all(j.method == "absolute" for j in cfg.joints)
        for i, jc in enumerate(self.joints):
            s = self.stored[i]
            if cfg.joints[i].method == "absolute" and s.get("by") in REUSABLE_FROM:
                jc.offset = float(s["offset"])  # an output encoder keeps its reference across power cycles

    @property
    def offsets(self) -> list[float]:
        return [j.offset for j in self.joints]

    def homed(self) -> list[bool]:
        return [j.homed for j in self.joints]

    def all_homed(self) -> bool:
        return all(j.homed for j in self.joints)

    def unhomed(self) -> list[int]:
        return [i for i, j in enumerate(self.joints) if not j.homed]

    def method(self, i: int) -> str:
        return self.cfg.joints[i].method

    def set(self, i: int, offset: float, by: str, at: str) -> None:
        j = self.joints[i]
        j.offset, j.homed, j.by, j.at = offset, True, by, at
        self.version += 1

    def observe(
        self, have: list[bool], ages: list[int], jumped: list[bool], left_mode: list[bool]
    ) -> list[int]:
        """After a cycle's read: absolute joints are homed once they answer; others lose their homing on
        a power-cycle sign. Returns the joints unhomed now (the caller logs and, if enabled, FAULTs)."""
        js = self.joints
        if self.all_absolute and js[0].homed and js[1].homed and js[2].homed:
            return []  # the usual cycle of absolute encoders: homed, and a power cycle cannot unhome them
        gap = self.cfg.power_cycle_gap_cycles
        out: list[int] = []
        for i in (0, 1, 2):
            j = self.joints[i]
            if not j.homed:
                if have[i] and ages[i] == 0 and self.cfg.joints[i].method == "absolute":
                    j.homed, j.by = True, j.by or "absolute"
                    self.version += 1
                continue
            if self.cfg.joints[i].method == "absolute":
                continue
            why = ""
            if ages[i] >= gap:
                why = f"no reply for {ages[i]} cycles"
            elif jumped[i]:
                why = "its position jumped"
            elif left_mode[i]:
                why = "it reports a fresh start"
            if why:
                j.homed = False
                self.version += 1
                self.events.append(f"joint {i} unhomed: {why} (motor power cycle?)")
                del self.events[:-8]
                out.append(i)
        return out

    def band(self, i: int, q_raw: float) -> float:
        """The band solution for joint i at replied angle q_raw (a stored stop/manual offset gives the
        sub-period part)."""
        s = self.stored[i]
        base = float(s["offset"]) if s.get("by") in REUSABLE_FROM else 0.0
        return band_offset(q_raw, base, self.cfg.joints[i].band, self.periods[i])

    def summary(self) -> list[dict]:
        return [
            {
                "homed": j.homed,
                "method": self.cfg.joints[i].method,
                "by": j.by,
                "offset": j.offset,
                "at": j.at,
            }
            for i, j in enumerate(self.joints)
        ]


class StopSeek:
    """The guided move of one joint to its mechanical stop, the others held: reference, torque cap, and
    the stall that ends it. Then a back-off move, then done."""

    def __init__(self, cfg: HomingConfig, joint: int, hold: Vec3, period: float) -> None:
        self.cfg = cfg
        self.jc: JointHoming = cfg.joints[joint]
        self.i = joint
        self.T = period
        self.q_ref = list(hold)
        self.start = hold[joint]
        self.v = 0.0
        self.phase = "seek"
        self.still = 0
        self.backoff_to = math.nan
        self.stall_cycles = max(1, round(cfg.stall_time_s / period))
        self.acc = self.jc.speed / 0.1  # reach the speed in 0.1 s (CHOSEN)

    def q_ref_tuple(self) -> Vec3:
        return (self.q_ref[0], self.q_ref[1], self.q_ref[2])

    def cap(self) -> float:
        return self.jc.torque

    def reference(self, q: Vec3) -> RefSample:
        i, jc = self.i, self.jc
        qr = self.q_ref
        if self.phase == "seek":
            self.v = min(jc.speed, self.v + self.acc * self.T)
            target = qr[i] + jc.direction * self.v * self.T
            lead = self.cfg.lead  # never further ahead of the joint than this: pressing, not winding up
            qr[i] = min(max(target, q[i] - lead), q[i] + lead)
            qd_i = jc.direction * self.v if qr[i] == target else 0.0
        elif self.phase == "backoff":
            step = jc.speed * self.T
            d = self.backoff_to - qr[i]
            qr[i] += max(-step, min(step, d))
            qd_i = 0.0 if abs(d) <= step else math.copysign(jc.speed, d)
            if abs(d) <= step:
                self.phase = "done"
        else:
            qd_i = 0.0
        qd = [0.0, 0.0, 0.0]
        qd[i] = qd_i
        return RefSample((qr[0], qr[1], qr[2]), (qd[0], qd[1], qd[2]), (0.0, 0.0, 0.0))

    def observe(self, q: Vec3, qd: Vec3, tau: Vec3) -> str | None:
        """'stalled' once the joint has stood still at the torque cap long enough; raises HomingError
        when it travelled max_travel without finding the stop."""
        if self.phase != "seek":
            return None
        i, jc = self.i, self.jc
        if abs(q[i] - self.start) > jc.max_travel:
            raise HomingError(
                f"joint {i} moved {abs(q[i] - self.start):.3f} rad without reaching its stop"
                f" (max_travel {jc.max_travel:g} rad)"
            )
        pressing = abs(tau[i]) >= 0.9 * jc.torque and tau[i] * jc.direction > 0.0
        if abs(qd[i]) < self.cfg.stall_velocity and pressing:
            self.still += 1
        else:
            self.still = 0
        return "stalled" if self.still >= self.stall_cycles else None

    def found(self, delta: float, q_now: float, limits: tuple[float, float]) -> None:
        """The stop was found and joint i's angles shifted by delta (the new calibration): the reference
        moves with them, then backs off ``backoff``, and at least to LIMIT_MARGIN inside the joint's
        position limits (a mechanical stop lies beyond them)."""
        at = q_now + delta
        self.q_ref[self.i] = at
        lo, hi = limits
        to = at - self.jc.direction * self.jc.backoff
        self.backoff_to = min(max(to, lo + LIMIT_MARGIN), hi - LIMIT_MARGIN)
        self.phase = "backoff" if self.backoff_to != at else "done"
