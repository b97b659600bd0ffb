"""The timing policy, apart from read / control / write (as ros2_control keeps it): the two pacings of the
loop, the run bounds, and the way out.

- ``clock``: an absolute timer (timing.PeriodicTimer: t_k = t_0 + kT); missed deadlines are skipped and
  counted; the reference follows wall time.
- ``replies``: cycle k+1 starts once every joint has answered cycle k (or after ``replies_timeout_s``);
  time advances exactly T per cycle; with ``throttle``, never ahead of the wall clock.

However the loop ends (a request, a signal, an exception), motors that may be enabled get zero torque,
then exit motor mode.
"""

from __future__ import annotations

import math
import time

from ndoarm.daemon.machine import Event
from ndoarm.daemon.realtime import apply as apply_realtime
from ndoarm.daemon.realtime import freeze_gc, unfreeze_gc
from ndoarm.daemon.safety import ACTIVE


class Pacing:
    """The loop's run methods (a mixin of Daemon)."""

    def run(self, max_cycles: int | None = None, max_time: float | None = None) -> None:
        """The loop, in the calling thread, until ``shutdown`` (or the given bounds). However it ends (a
        request, a signal, an exception), motors that may be enabled get zero torque then exit."""
        rt = self.cfg.timing.rt
        self.granted = apply_realtime(rt, self.log)  # RealtimeNotGrantedError: rt.required, before any cycle
        self.running = True
        freeze_gc(rt.gc_freeze)
        self.log.info("loop_started", pacing=self.pacing, period_s=self.T, controller=self.controller.name)
        try:
            if self.pacing == "clock":
                self._run_clock(max_cycles, max_time)
            else:
                self._run_replies(max_cycles, max_time)
        except BaseException as exc:
            self.log.error("loop_aborted", error=f"{type(exc).__name__}: {exc}", state=self.state.name)
            raise
        finally:
            unfreeze_gc(rt.gc_freeze)
            self.running = False
            self.final_frames()
            self.requests_desk.fail_pending()
            self.log.info("loop_stopped", cycles=self.stats.cycles, state=self.state.name)

    def _step(self, k: int, late: float, max_cycles: int | None, max_time: float | None) -> bool:
        """Run cycle k (with its wake lateness), record its timing; True once a run bound is reached.
        ``compute`` is ndod's own: the time an embedded simulated arm spent answering inside the cycle's
        sends (``bus.arm_s``) is taken out of it and recorded apart (``arm``)."""
        bus = self.bus
        arm0 = getattr(bus, "arm_s", 0.0)  # a stand-in bus (benches, tests) may not have it
        t0 = time.perf_counter()
        self.k = k
        self.t = k * self.T
        self.lateness = late
        self.cycle(self.clock())
        self.arm = arm = getattr(bus, "arm_s", 0.0) - arm0
        self.compute = time.perf_counter() - t0 - arm
        self.stats.record(late, self.compute, arm)
        if self.on_cycle is not None:
            self.on_cycle(self)
        return (max_cycles is not None and self.stats.cycles >= max_cycles) or (
            max_time is not None and self.t >= max_time
        )

    def _run_clock(self, max_cycles: int | None, max_time: float | None) -> None:
        timer = self.timer
        timer.start()
        self.loop_span = (time.monotonic(), math.nan)
        while not self._stop_loop.is_set():
            k, late = timer.wait()
            if self._step(k, late, max_cycles, max_time):
                break
        self.loop_span = (self.loop_span[0], time.monotonic())

    def _run_replies(self, max_cycles: int | None, max_time: float | None) -> None:
        """Cycle k+1 starts once every joint has answered cycle k (or after ``replies_timeout_s``); time
        advances exactly T per cycle; with ``throttle``, never ahead of the wall clock."""
        timeout = self.cfg.timing.replies_timeout_s
        throttle = self.cfg.timing.throttle
        wall0 = self.clock()
        k = 0
        while not self._stop_loop.is_set():
            deadline = self.clock() + timeout
            while not self.feedback.all_fresh and not self._stop_loop.is_set():
                remaining = deadline - self.clock()
                if remaining <= 0:
                    break
                if self.bus.wait(min(remaining, 0.05)) is not None:
                    self._take(self.clock())
            if throttle:
                ahead = wall0 + k * self.T - self.clock()
                if ahead > 0:
                    time.sleep(ahead)
            if self._step(k, 0.0, max_cycles, max_time):
                break
            k += 1

    def final_frames(self) -> None:
        """On the way out: if the motors may still be enabled, zero torque and exit motor mode, then give
        the frames time to leave (the replies to the exit frames prove they did). Idempotent."""
        if self._exit_done.is_set():
            return
        if self.state in ACTIVE:
            self.go(Event.LOOP_ENDED)
            for arb, data in self.zero_and_exit():
                self.bus.send(arb, data)
            self.log.info("final_frames", frames="zero torque then exit motor mode, every joint")
        deadline = self.clock() + 0.02
        while self.clock() < deadline and self.bus.wait(0.005) is not None:
            pass
        self._exit_done.set()
