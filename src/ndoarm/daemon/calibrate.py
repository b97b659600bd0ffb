"""The loop's homing side (a mixin of Daemon): the ``home``, ``zero`` and ``clear_faults`` requests,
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

from ndoarm.control.controllers import ArmState, RefSample
from ndoarm.control.model import Vec3
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.homing import Calibration, HomingError, StopSeek
from ndoarm.daemon.homing_config import ambiguity_period
from ndoarm.daemon.machine import Event
from ndoarm.daemon.safety import ACTIVE

Frames = list[tuple[int, bytes]]


class HomingRequests:
    """Needs the Daemon's cfg, cal, feedback, codec, controller, motion, safety, log, state."""

    seek: StopSeek | None
    seek_queue: list[int]

    def _init_homing(self, stored: list[dict[str, Any]] | None) -> None:
        periods = tuple(ambiguity_period(j) for j in self.cfg.joints)
        self.cal = Calibration(self.cfg.homing, periods, stored)  # type: ignore[arg-type]
        for i, off in enumerate(self.cal.offsets):
            self.feedback.set_offset(i, off)
        self.seek = None  # the guided move of HOMING
        self.seek_queue = []
        self.home_at = ""
        self.power_fault: str | None = None  # this cycle's power-cycle sign while enabled

    def _limits_apply(self) -> list[bool]:
        """Which joints' position limits mean something this cycle: the homed ones, but not the one
        seeking its stop (beyond its limits; the guided move's own bounds apply)."""
        homed = self.cal.homed()
        if self.seek is not None:
            homed[self.seek.i] = False
        return homed

    def _joint_label(self, i: int) -> str:
        return f"joint {i} ({self.cfg.joints[i].name})"

    def _replies_ok(self, joints: list[int]) -> None:
        fb = self.feedback
        for i in joints:
            if not fb.have[i] or fb.ages[i] > self.cfg.safety.max_missed_replies:
                raise RequestError("refused", f"{self._joint_label(i)} is silent (no recent reply)")
            if fb.faults[i]:
                name = self.safety.fault_name(i, fb.faults[i])
                raise RequestError(
                    "refused",
                    f"{self._joint_label(i)} reports fault {fb.faults[i]:#x} ({name}): clear-faults",
                )

    def _home(self, a: dict[str, Any]) -> tuple[Frames | None, Any]:
        self._guard(Event.HOME)
        joints = a.get("joints") or [0, 1, 2]
        at = str(a.get("at", ""))
        self._replies_ok([0, 1, 2])
        cal, fb = self.cal, self.feedback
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
                    raise RequestError("refused", f"cannot home {self._joint_label(i)}: {exc}") from None
            elif m == "manual":
                raise RequestError(
                    "refused",
                    f"{self._joint_label(i)} is homed manually: hold it at its pose, then"
                    f" `ndoctl zero --joint {i}`",
                )
            else:
                stops.append(i)
        for i, (off, by) in now.items():
            cal.set(i, off, by, at)
            fb.set_offset(i, off)
            self.log.info("homed", joint=i, by=by, offset=off, q=fb.q[i], k=self.k)
        result = {"homed": sorted(now), "moving": stops, "joints": cal.summary()}
        if not stops:
            return None, {**result, "state": self.state.name}
        fb_q = fb.position()
        why = self.safety.check_enable(fb_q, fb.ages, fb.faults, fb.have, fb.temperature, cal.homed())
        if why:
            raise RequestError("refused", f"not homing: {why}")
        self.home_at = at
        self.seek_queue = stops[1:]
        self.seek = StopSeek(self.cfg.homing, stops[0], fb_q, self.T)
        self.motion.hold(fb_q)
        self.governor.reset(fb_q)
        self.safety.reset_saturation()
        self.controller.reset(ArmState(fb_q, fb.velocity()))
        self._go(Event.SEEK, f"home: guided moves to the stops of joints {stops}")
        return [self.codec.special(i, "enter") for i in range(3)], {**result, "state": "HOMING"}

    def _homing_reference(self) -> RefSample:
        assert self.seek is not None
        return self.seek.reference(self.feedback.position())

    def _homing_cap(self, q: Vec3, qd: Vec3, tau: Vec3) -> Vec3:
        """The seeking joint's torque capped; the stall found -> its calibration; the last joint backed
        off -> HOLD. A joint that travels too far without a stall raises HomingError (-> FAULT)."""
        s = self.seek
        assert s is not None
        i, cap = s.i, s.cap()
        out = list(tau)
        out[i] = max(-cap, min(cap, out[i]))
        if s.observe(q, qd, (out[0], out[1], out[2])) == "stalled":
            fb = self.feedback
            delta = self.cfg.homing.joints[i].angle - q[i]
            off = fb.offset[i] + delta
            self.cal.set(i, off, "stop", self.home_at)
            fb.set_offset(i, off)
            self.governor.shift(i, delta)
            s.found(delta, q[i], self.cfg.safety.position_limits[i])
            self.log.info("homed", joint=i, by="stop", offset=off, q=fb.q[i], k=self.k)
        elif s.phase == "done":
            if self.seek_queue:
                nxt = self.seek_queue.pop(0)
                self.seek = StopSeek(self.cfg.homing, nxt, s.q_ref_tuple(), self.T)
            else:
                self.seek = None
                self.motion.hold(s.q_ref_tuple())
                self._go(Event.HOMED)
        return (out[0], out[1], out[2])

    def _zero(self, a: dict[str, Any]) -> tuple[Frames | None, Any]:
        self._guard(Event.ZERO)
        i = a.get("joint")
        if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i <= 2:
            raise RequestError("bad_request", f"zero needs a joint 0, 1 or 2, got {i!r}")
        pose = a.get("pose")
        pose = self.cfg.homing.joints[i].angle if pose is None else pose
        if not isinstance(pose, int | float) or isinstance(pose, bool) or pose != pose:
            raise RequestError("bad_request", f"zero: the pose must be an angle in rad, got {pose!r}")
        self._replies_ok([i])
        fb = self.feedback
        frames: Frames | None = None
        if a.get("frame"):  # the motor's own zero moves: its next reply reads ~0
            off = float(pose)
            fb.forget(i)
            frames = [
                self.codec.special(i, "zero") if k == i else self.codec.encode_torque(k, 0.0)
                for k in range(3)
            ]
        else:
            off = float(pose) - (fb.q[i] - fb.offset[i])
        self.cal.set(i, off, "manual", str(a.get("at", "")))
        fb.set_offset(i, off)
        if a.get("frame"):
            fb.q[i] = float(pose)
        self.log.info(
            "homed", joint=i, by="manual", pose=pose, offset=off, frame=bool(a.get("frame")), k=self.k
        )
        return frames, {"joint": i, "pose": pose, "offset": off, "joints": self.cal.summary()}

    def _clear_faults(self) -> tuple[Frames | None, Any]:
        self._guard(Event.CLEAR_FAULTS)
        frames: Frames = []
        sent = []
        for i, j in enumerate(self.cfg.joints):
            if not self.feedback.faults[i]:
                continue
            sent.append(i)
            sp = self.codec.special
            if j.motor.reply == "damiao8":
                frames.append(sp(i, "clear"))
            else:  # no clear frame: what the firmware needs is a fresh entry into motor mode
                frames += [sp(i, "exit"), sp(i, "enter"), self.codec.encode_torque(i, 0.0), sp(i, "exit")]
        self.log.info("clear_faults", joints=sent, k=self.k)
        return (frames or None), {"sent": sent, "state": self.state.name}

    def _check_power_cycles(self) -> str | None:
        """After the read: a power-cycle sign unhomes a joint; if the motors are enabled, FAULT."""
        fb = self.feedback
        active = self.state in ACTIVE
        left = [e is False for e in fb.enabled] if active else _NO3
        out = self.cal.observe(fb.have, fb.ages, fb.jumped, left)
        if not out:
            return None
        for i in out:
            self.log.warning("unhomed", joint=i, why=self.cal.events[-1], k=self.k)
        return f"power_cycle: {'; '.join(self.cal.events[-len(out) :])}; home again" if active else None


_NO3 = [False, False, False]
