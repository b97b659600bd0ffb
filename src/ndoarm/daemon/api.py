"""The in-process request API of the loop (tests, the benches, embedding): blocking calls from any thread
into the loop's request queue, trajectory loading in the caller's thread, status and statistics. ndod's
service process reaches the same requests through ``link`` instead."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ndoarm.control.adapt import friction_summary
from ndoarm.control.payload import payload_summary
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.gains import change
from ndoarm.daemon.machine import Event
from ndoarm.daemon.requests import Request
from ndoarm.daemon.safety import State
from ndoarm.trajectory import load_waypoints


def now_iso() -> str:
    """The calibration's date (the caller's clock: never read in the loop's cycle)."""
    return datetime.now(UTC).isoformat(timespec="seconds")


class RequestApi:
    """The in-process API (a mixin of Daemon)."""

    def _call(self, kind: str, timeout: float = 2.0, **args: Any) -> Any:
        if not self.running:
            raise RequestError("not_running", "the control loop is not running")
        req = Request(kind, args)
        self.requests.put(req)
        if not req.done.wait(timeout):
            raise RequestError(
                "timeout", f"the control loop did not take the {kind} request within {timeout:g} s"
            )
        if req.error is not None:
            raise req.error
        return req.result

    def enable(self) -> Any:
        return self._call("enable")

    def disable(self) -> Any:
        return self._call("disable")

    def estop(self) -> Any:
        return self._call("estop")

    def reset(self) -> Any:
        return self._call("reset")

    def home(self, joints: list[int] | None = None) -> Any:
        return self._call("home", joints=joints, at=now_iso())

    def zero(self, joint: int, pose: float | None = None, frame: bool = False) -> Any:
        return self._call("zero", joint=joint, pose=pose, frame=frame, at=now_iso())

    def clear_faults(self) -> Any:
        return self._call("clear_faults")

    def stream_begin(self) -> Any:
        return self._call("stream_begin")

    def setpoint(self, q: Any, qd: Any = None, qdd: Any = None) -> Any:
        return self._call(
            "setpoint", q=list(q), qd=None if qd is None else list(qd), qdd=None if qdd is None else list(qdd)
        )

    def stream_end(self) -> Any:
        return self._call("stream_end")

    def stop_motion(self) -> Any:
        return self._call("stop")

    def shutdown(self, timeout: float = 2.0) -> None:
        """Stop the loop: zero torque, exit motor mode, return once the frames are out."""
        if self.running:
            try:
                self._call("shutdown", timeout=timeout)
            except RequestError:
                self._stop_loop.set()
        else:
            self._stop_loop.set()
        self._exit_done.wait(timeout)

    def request_shutdown(self, why: str = "shutdown") -> None:
        """Non-blocking and reentrant (signal handlers): the loop zeroes torque, exits motor mode, returns."""
        self.requests.put(Request("shutdown", {"why": why}))
        if not self.running:
            self._stop_loop.set()

    def start(self, name: str = "paper") -> Any:
        self.guard(Event.START)  # before the plan is built (the loop checks again when it takes it)
        from_q = self.motion.hold_q
        plan, n = self.store.plan(name, from_q)
        return self._call("start", plan=plan, approach_n=n, name=name, from_q=from_q)

    def add_trajectory(self, tr: Any) -> dict[str, Any]:
        return self.store.add(tr)

    def load(self, path: str | Path, name: str | None = None) -> dict[str, Any]:
        """In-process convenience: read a waypoint file in the caller's process and store it (ndod itself
        never opens a path a client names: ndoctl reads the file and sends the waypoints)."""
        p = Path(path)
        return self.store.load(name or p.stem, load_waypoints(p))

    def list_trajectories(self) -> list[dict[str, Any]]:
        return self.store.listing()

    def gains(self, changes: dict[str, Any]) -> Any:
        """In-process: validate ``changes`` ({"reaching.k2": [..], ...}) as ndod's service does, apply."""
        c = self.controller.cfg
        new, diff, ev = change(c, changes, self.cfg.safety.torque_limit, self.cfg.arm.scaled(c.hbar))
        res = self._call("gains_set", config=new, diff=diff)
        return {**res, "observer_eigenvalues": ev}

    def status(self) -> dict[str, Any]:
        fb = self.feedback
        cal = self.cal.summary()
        return {
            "state": self.state.name,
            "fault": self.fault_reason,
            "fault_k": self.fault_k,
            "pacing": self.pacing,
            "controller": self.controller.name,
            "k": self.k,
            "t": self.t,
            "trajectory": self.motion.plan_name if self.state in (State.RUNNING, State.STOPPING) else "",
            "hold_q": list(self.motion.hold_q),
            "bus": {
                "state": self.bus.state,
                "channel": self.cfg.bus.channel,
                "path": self.bus.path,
                "error_frames": self.bus.counters.error_frames,
                "send_errors": self.bus.counters.send_errors,
                "tx_overflows": self.bus.counters.tx_overflows,
            },
            "streaming": None
            if self.stream is None
            else {
                "received": self.stream.received,
                "superseded": self.stream.superseded,
                "interval_s": self.stream.interval,
                "since_last_s": (self.k - self.stream.last_k) * self.T,
            },
            "homing": {
                "all_homed": self.cal.all_homed(),
                "seeking": None if self.seek is None else {"joint": self.seek.i, "phase": self.seek.phase},
                "queue": list(self.seek_queue),
                "events": list(self.cal.events),
                "version": self.cal.version,
            },
            "rt": {"granted": self.granted.get("granted", {}), "missing": self.granted.get("missing", [])},
            "joints": [
                {
                    "name": j.name,
                    "q": fb.q[i],
                    "qd": fb.qd[i],
                    "q_ref": self.motion.ref.q[i],
                    "q_ref_meas": self.motion.ref_meas_q[i],  # the reference at q's instant
                    "tau": self.tau[i],
                    "dhat": self.controller.last_dhat[i],
                    "reply_age_cycles": fb.ages[i] if fb.have[i] else None,
                    "fault": fb.faults[i],
                    "fault_name": self.safety.fault_name(i, fb.faults[i]),
                    "temperature_warning": i in self.warm,
                    "temperature": fb.temperature[i],
                    **{f"homing_{k}": v for k, v in cal[i].items()},
                }
                for i, j in enumerate(self.cfg.joints)
            ],
        }

    def stats_summary(self) -> dict[str, Any]:
        c = self.codec.counters
        fc = self.feedback.counters
        return {
            **self.stats.summary(),
            "pacing": self.pacing,
            "achieved_rate_hz": (self.k + 1) / (self.loop_span[1] - self.loop_span[0])
            if self.pacing == "clock" and math.isfinite(self.loop_span[1])
            else None,
            "overruns": self.timer.overruns,
            "skipped_cycles": self.timer.skipped,
            "clamped": {"safety": list(self.safety.counters.clamped), "codec": list(c.clamped)},
            "rejected_frames": dict(c.rejected),
            "motor_fault_replies": list(c.motor_faults),
            "faults": self.safety.counters.faults,
            "friction_ff": friction_summary(self.controller),
            "payload": payload_summary(self.controller),
            "feedback": {
                "stale_cycles": self.safety.counters.stale_cycles,
                "predicted_cycles": self.safety.counters.predicted_cycles,
                "stale_replies": fc.stale_replies,
                "truncated_drains": fc.truncated_drains,
                "inconsistent": fc.inconsistent,
            },
            "bus": {
                "sent": self.bus.counters.sent,
                "send_errors": self.bus.counters.send_errors,
                "tx_overflows": self.bus.counters.tx_overflows,
                "recv_errors": self.bus.counters.recv_errors,
                "received": self.bus.counters.received,
                "error_frames": self.bus.counters.error_frames,
                "error_kinds": dict(self.bus.counters.error_kinds),
                "state": self.bus.state,
            },
        }
