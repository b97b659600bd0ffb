"""The loop's streaming side (a mixin of Daemon): ``stream_begin`` (HOLD -> STREAMING), the setpoints
(checked by the service process, or by ``setpoint`` in-process), ``stream_end`` and the holdover, both a
smooth stop to rest (-> STOPPING -> HOLD). daemon/streaming.py holds the pure parts."""

from __future__ import annotations

from typing import Any

from ndoarm.control.controllers import RefSample
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.machine import Event
from ndoarm.daemon.safety import State
from ndoarm.daemon.streaming import Stream, check_setpoint


class StreamRequests:
    """Needs the Daemon's cfg, motion, state, k, T, log."""

    stream: Stream | None = None  # the STREAMING reference; none until stream_begin

    def _stream_begin(self) -> tuple[None, Any]:
        self._guard(Event.STREAM_BEGIN)
        self.stream = Stream(
            self.cfg.streaming, self.T, self.motion.hold_q, self.k, self.cfg.safety.jerk_limit
        )
        self._go(Event.STREAM_BEGIN)
        return None, {"state": "STREAMING", "from_q": list(self.motion.hold_q), **self._stream_limits()}

    def _stream_limits(self) -> dict[str, Any]:
        c = self.cfg.streaming
        return {"holdover_s": c.holdover_s, "max_step": c.max_step}

    def _stream_end(self, why: str = "stream_end") -> tuple[None, Any]:
        self._guard(Event.STREAM_END)
        stop_s = self._stream_stop(Event.STREAM_END, why)
        return None, {"state": "STOPPING", "stop_s": stop_s}

    def _stream_stop(self, event: Event, why: str) -> float:
        assert self.stream is not None
        self.stream = None  # the stop starts from the governed reference (motion.ref)
        stop_s = self.motion.begin_stop(self.k, self.cfg.streaming.stop_time_s)
        self._go(event, why)
        return stop_s

    def _setpoint(self, a: dict[str, Any]) -> tuple[None, Any]:
        """In-process: check, then take (ndod's service process checks and forwards instead)."""
        s = self.stream
        self._guard(Event.SETPOINT)
        assert s is not None
        sf = self.cfg.safety
        try:
            q, qd, qdd = check_setpoint(
                a, s.last_q, sf.position_limits, sf.velocity_limit, self.cfg.streaming.max_step
            )
        except ValueError as exc:
            raise RequestError("refused", f"setpoint refused: {exc}") from None
        s.on_setpoint(self.k, q, qd, qdd)
        return None, {"accepted": s.received}

    def take_setpoint(self, a: dict[str, Any]) -> None:
        """A setpoint the service process checked (no answer: it answered the client already)."""
        s = self.stream
        if self.state != State.STREAMING or s is None:
            return
        if s.last_k == self.k:
            s.superseded += 1
        s.on_setpoint(self.k, tuple(a["q"]), _vec(a.get("qd")), _vec(a.get("qdd")))  # type: ignore[arg-type]

    def _stream_reference(self) -> RefSample:
        s = self.stream
        assert s is not None
        if s.expired(self.k):
            held = (self.k - s.last_k) * self.T
            self._stream_stop(
                Event.HOLDOVER, f"stream holdover: no setpoint for {held:.3f} s, stopping to rest"
            )
            ref, _ = self.motion.reference(self.k)
            return ref
        self.motion.ref = s.reference(self.k)
        return self.motion.ref


def _vec(v: Any) -> tuple[float, float, float] | None:
    return None if v is None else (float(v[0]), float(v[1]), float(v[2]))
