"""The loop's homing desk: it owns the calibration and the homing run (the guided move of HOMING and
the joints queued after it), and answers the ``home``, ``zero`` and ``clear_faults`` requests,
the HOMING state's reference and torque cap, and the power-cycle check after each read
(daemon/homing.py holds the pure parts; docs/safety.md, "Homing").

``home`` (IDLE): absolute and band joints are homed at once from their replies; ``stop`` joints then,
one by one, through HOMING: the motors enabled, the others held, a guided move at low speed and capped
torque until the stall, the offset set from the stop's angle, a back-off; then HOLD. A manual joint is
refused with what to do (``zero``). ``zero`` (IDLE): the joint held at a known pose becomes that pose,
by a stored offset or the motor's set-zero frame. ``clear_faults`` (IDLE / FAULT): the model's clear
frame (Damiao) or exit / re-enter / exit motor mode (others); the caller re-checks the replies.
"""

from __future__ import annotations

from typing import Any

from ndoarm.control.controllers import RefSample
from ndoarm.control.model import Vec3
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.homing import Calibration, HomingError, StopSeek
from ndoarm.daemon.homing_config import ambiguity_period
from ndoarm.daemon.machine import Event
from ndoarm.daemon.safety import ACTIVE

Frames = list[tuple[int, bytes]]


class HomingDesk:
    """Calibration and homing of the daemon ``d`` (its cfg, feedback, codec, controller, motion,
    governor, safety, machine, log, k, T)."""

    def __init__(self, d: Any, stored: list[dict[str, Any]] | None) -> None:
        self.d = d
        periods = tuple(ambiguity_period(j) for j in d.cfg.joints)
        self.cal = Calibration(d.cfg.homing, periods, stored)  # type: ignore[arg-type]
        for i, off in enumerate(self.cal.offsets):
            d.feedback.set_offset(i, off)
        self.seek: StopSeek | None = None  # the guided move of HOMING
        self.seek_queue: list[int] = []
        self.home_at = ""
        self.power_fault: str | None = None  # this cycle's power-cycle sign while enabled

    def limits_apply(self) -> list[bool]:
        """Which joints' position limits mean something this cycle: the homed ones, but not the one
        seeking its stop (beyond its limits; the guided move's own bounds apply)."""
        js = self.cal.joints
        homed = [js[0].homed, js[1].homed, js[2].homed]  # Calibration.homed(), written out
        if self.seek is not None:
            homed[self.seek.i] = False
        return homed

    def label(self, i: int) -> str:
        return f"joint {i} ({self.d.cfg.joints[i].name})"

    def replies_ok(self, joints: list[int]) -> None:
        fb = self.d.feedback
        for i in joints:
            if not fb.have[i] or fb.ages[i] > self.d.cfg.safety.max_missed_replies:
                raise RequestError("refused", f"{self.label(i)} is silent (no recent reply)")
            if fb.faults[i]:
                name = self.d.safety.fault_name(i, fb.faults[i])
                raise RequestError(
                    "refused",
                    f"{self.label(i)} reports fault {fb.faults[i]:#x} ({name}): clear-faults",
                )

    def home(self, a: dict[str, Any]) -> tuple[Frames | None, Any]:
        self.d.guard(Event.HOME)
        joints = a.get("joints") or [0, 1, 2]
        at = str(a.get("at", ""))
        self.replies_ok([0, 1, 2])
        cal, fb = self.cal, self.d.feedback
        now: dict[int, tuple[float, str]] = {}
        stops: list[int] = []
        for i in joints:
            m = cal.method(i)
            q_raw = fb.q[i] - fb.offset[i]
            if m == "absolute":
                now[i] = (fb.offset[i], "absolute")
            elif m == "band":
                try:
                    now[i] = (cal.band(i, q_raw), "band")
                except HomingError as exc:
                    raise RequestError("refused", f"cannot home {self.label(i)}: {exc}") from None
            elif m == "manual":
                raise RequestError(
                    "refused",
                    f"{self.label(i)} is homed manually: hold it at its pose, then `ndoctl zero --joint {i}`",
                )
            else:
                stops.append(i)
        for i, (off, by) in now.items():
            cal.set(i, off, by, at)
            fb.set_offset(i, off)
            self.d.log.info("homed", joint=i, by=by, offset=off, q=fb.q[i], k=self.d.k)
        result = {"homed": sorted(now), "moving": stops, "joints": cal.summary()}
        if not stops:
            return None, {**result, "state": self.d.state.name}
        fb_q = fb.position()
        why = self.d.safety.check_enable(fb_q, fb.ages, fb.faults, fb.have, fb.temperature, cal.homed())
        if why:
            raise RequestError("refused", f"not homing: {why}")
        self.home_at = at
        self.seek_queue = stops[1:]
        self.seek = StopSeek(self.d.cfg.homing, stops[0], fb_q, self.d.T)
        self.d.hold_here(fb_q)
        self.d.go(Event.SEEK, f"home: guided moves to the stops of joints {stops}")
        return [self.d.codec.special(i, "enter") for i in range(3)], {**result, "state": "HOMING"}

    def reference(self) -> RefSample:
        assert self.seek is not None
        return self.seek.reference(self.d.feedback.position())

    def cap(self, q: Vec3, qd: Vec3, tau: Vec3) -> Vec3:
        """The seeking joint's torque capped; the stall found -> its calibration; the last joint backed
        off -> HOLD. A joint that travels too far without a stall raises HomingError (-> FAULT)."""
        s = self.seek
        assert s is not None
        i, cap = s.i, s.cap()
        out = list(tau)
        out[i] = max(-cap, min(cap, out[i]))
        if s.observe(q, qd, (out[0], out[1], out[2])) == "stalled":
            fb = self.d.feedback
            delta = self.d.cfg.homing.joints[i].angle - q[i]
            off = fb.offset[i] + delta
            self.cal.set(i, off, "stop", self.home_at)
            fb.set_offset(i, off)
            self.d.governor.shift(i, delta)
            lo, hi = self.d.cfg.safety.position_limits[i]
            m = self.d.cfg.safety.limit_margin  # back off into the governed range, not just the limits
            s.found(delta, q[i], (lo + m, hi - m))
            self.d.log.info("homed", joint=i, by="stop", offset=off, q=fb.q[i], k=self.d.k)
        elif s.phase == "done":
            if self.seek_queue:
                nxt = self.seek_queue.pop(0)
                self.seek = StopSeek(self.d.cfg.homing, nxt, s.q_ref_tuple(), self.d.T)
            else:
                self.seek = None
                self.d.motion.hold(s.q_ref_tuple())
                self.d.go(Event.HOMED)
        return (out[0], out[1], out[2])

    def zero(self, a: dict[str, Any]) -> tuple[Frames | None, Any]:
        self.d.guard(Event.ZERO)
        i = a.get("joint")
        if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i <= 2:
            raise RequestError("bad_request", f"zero needs a joint 0, 1 or 2, got {i!r}")
        pose = a.get("pose")
        pose = self.d.cfg.homing.joints[i].angle if pose is None else pose
        if not isinstance(pose, int | float) or isinstance(pose, bool) or pose != pose:
            raise RequestError("bad_request", f"zero: the pose must be an angle in rad, got {pose!r}")
        self.replies_ok([i])
        fb = self.d.feedback
        frames: Frames | None = None
        if a.get("frame"):  # the motor's own zero moves: its next reply reads ~0
            off = float(pose)
            fb.forget(i)
            frames = [
                self.d.codec.special(i, "zero") if k == i else self.d.codec.encode_torque(k, 0.0)
                for k in range(3)
            ]
        else:
            off = float(pose) - (fb.q[i] - fb.offset[i])
        self.cal.set(i, off, "manual", str(a.get("at", "")))
        fb.set_offset(i, off)
        if a.get("frame"):
            fb.q[i] = float(pose)
        self.d.log.info(
            "homed", joint=i, by="manual", pose=pose, offset=off, frame=bool(a.get("frame")), k=self.d.k
        )
        return frames, {"joint": i, "pose": pose, "offset": off, "joints": self.cal.summary()}

    def clear_faults(self) -> tuple[Frames | None, Any]:
        self.d.guard(Event.CLEAR_FAULTS)
        frames: Frames = []
        sent = []
        for i, j in enumerate(self.d.cfg.joints):
            if not self.d.feedback.faults[i]:
                continue
            sent.append(i)
            sp = self.d.codec.special
            if j.motor.reply == "damiao8":
                frames.append(sp(i, "clear"))
            else:  # no clear frame: what the firmware needs is a fresh entry into motor mode
                frames += [sp(i, "exit"), sp(i, "enter"), self.d.codec.encode_torque(i, 0.0), sp(i, "exit")]
        self.d.log.info("clear_faults", joints=sent, k=self.d.k)
        return (frames or None), {"sent": sent, "state": self.d.state.name}

    def check_power_cycles(self) -> str | None:
        """After the read: a power-cycle sign unhomes a joint; if the motors are enabled, FAULT."""
        fb, cal = self.d.feedback, self.cal
        js = cal.joints
        if cal.all_absolute and js[0].homed and js[1].homed and js[2].homed:
            return None  # absolute encoders, homed: nothing unhomes them (Calibration.observe's own check)
        active = self.d.machine.state in ACTIVE
        en = fb.enabled
        left = [en[0] is False, en[1] is False, en[2] is False] if active else _NO3
        out = cal.observe(fb.have, fb.ages, fb.jumped, left)
        if not out:
            return None
        for i in out:
            self.d.log.warning("unhomed", joint=i, why=self.cal.events[-1], k=self.d.k)
        return f"power_cycle: {'; '.join(self.cal.events[-len(out) :])}; home again" if active else None


_NO3 = [False, False, False]
