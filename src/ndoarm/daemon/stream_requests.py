"""The loop's streaming desk: owns the stream (the STREAMING source) from ``stream_begin`` (HOLD ->
STREAMING) to ``stream_end`` or the holdover, both a smooth stop to rest (-> STOPPING -> HOLD); takes
the setpoints (checked by the service process, or by ``setpoint`` in-process). daemon/streaming.py
holds the pure parts; the state changes go through the daemon's machine."""

from __future__ import annotations

from typing import Any

from ndoarm.control.controllers import RefSample
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.machine import Event
from ndoarm.daemon.safety import State
from ndoarm.daemon.streaming import Stream, check_setpoint


class StreamDesk:
    """The stream of the daemon ``d`` (its cfg, motion, machine, k, T)."""

    def __init__(self, d: Any) -> None:
        self.d = d
        self.stream: Stream | None = None  # the STREAMING source; none outside STREAMING

    def begin(self) -> tuple[None, Any]:
        self.d.guard(Event.STREAM_BEGIN)
        self.stream = Stream(
            self.d.cfg.streaming, self.d.T, self.d.motion.hold_q, self.d.k, self.d.cfg.safety.jerk_limit
        )
        self.d.go(Event.STREAM_BEGIN)
        return None, {"state": "STREAMING", "from_q": list(self.d.motion.hold_q), **self.limits()}

    def limits(self) -> dict[str, Any]:
        c = self.d.cfg.streaming
        return {"holdover_s": c.holdover_s, "max_step": c.max_step}

    def end(self, why: str = "stream_end") -> tuple[None, Any]:
        self.d.guard(Event.STREAM_END)
        stop_s = self.stop(Event.STREAM_END, why)
        return None, {"state": "STOPPING", "stop_s": stop_s}

    def stop(self, event: Event, why: str) -> float:
        assert self.stream is not None
        self.stream = None  # the stop starts from the governed reference (motion.ref)
        stop_s = self.d.motion.begin_stop(self.d.k, self.d.cfg.streaming.stop_time_s)
        self.d.go(event, why)
        return stop_s

    def setpoint(self, a: dict[str, Any]) -> tuple[None, Any]:
        """In-process: check, then take (ndod's service process checks and forwards instead)."""
        s = self.stream
        self.d.guard(Event.SETPOINT)
        assert s is not None
        sf = self.d.cfg.safety
        try:
            q, qd, qdd = check_setpoint(
                a, s.last_q, sf.position_limits, sf.velocity_limit, self.d.cfg.streaming.max_step
            )
        except ValueError as exc:
            raise RequestError("refused", f"setpoint refused: {exc}") from None
        s.on_setpoint(self.d.k, q, qd, qdd)
        return None, {"accepted": s.received}

    def take(self, a: dict[str, Any]) -> None:
        """A setpoint the service process checked (no answer: it answered the client already)."""
        s = self.stream
        if self.d.state != State.STREAMING or s is None:
            return
        if s.last_k == self.d.k:
            s.superseded += 1
        s.on_setpoint(self.d.k, tuple(a["q"]), _vec(a.get("qd")), _vec(a.get("qdd")))  # type: ignore[arg-type]

    def reference(self) -> RefSample:
        s = self.stream
        assert s is not None
        if s.expired(self.d.k):
            held = (self.d.k - s.last_k) * self.d.T
            self.stop(Event.HOLDOVER, f"stream holdover: no setpoint for {held:.3f} s, stopping to rest")
            ref, _ = self.d.motion.reference(self.d.k)
            return ref
        return s.reference(self.d.k)


def _vec(v: Any) -> tuple[float, float, float] | None:
    return None if v is None else (float(v[0]), float(v[1]), float(v[2]))
