"""The loop's timing policy, apart from read / update / write (as ros2_control keeps its sleeping
policies): absolute deadlines t_k = t_0 + k T with clock_nanosleep(TIMER_ABSTIME), an optional spin tail,
overrun skipping, allocation-free statistics, and the real-time process setup."""

from __future__ import annotations

import bisect
import ctypes
import ctypes.util
import math
import time
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from ndoarm.config import FieldError, Key, load

CLOCK_MONOTONIC = 1
TIMER_ABSTIME = 1
PR_SET_TIMERSLACK = 29
MCL_CURRENT, MCL_FUTURE = 1, 2

PACINGS = ("clock", "replies")
CPUS = 1024  # glibc's CPU_SETSIZE: the CPU numbers sched_setaffinity takes (FOUND)


@dataclass(frozen=True, slots=True)
class RtConfig:
    sched_fifo_priority: Annotated[
        int | None,
        Key(
            "SCHED_FIFO priority, e.g. 50; null: leave the scheduler alone", "", 1, 99, expect="1..99 or null"
        ),
    ] = None
    mlockall: Annotated[bool, Key("mlockall(MCL_CURRENT | MCL_FUTURE): no page faults in the loop")] = False
    cpu_affinity: Annotated[
        tuple[int, ...] | None,
        Key(
            "the CPUs ndod may run on (sched_setaffinity); null: any",
            "",
            0,
            CPUS - 1,
            expect="a list of CPU numbers or null",
        ),
    ] = None
    gc_freeze: Annotated[bool, Key("gc.collect(); gc.freeze(); gc.disable() once started")] = True
    timer_slack_ns: Annotated[
        int | None,
        Key(
            "the timer slack (PR_SET_TIMERSLACK); null: the kernel's; bound CHOSEN: 1 ms, a period at 1 kHz",
            "ns",
            1,
            1e6,
        ),
    ] = 1
    required: Annotated[bool, Key("a grant missing after the setup is an error: no READY, exit 7")] = False

    def __post_init__(self) -> None:
        if self.cpu_affinity == ():
            raise FieldError("cpu_affinity", "expected a list of CPU numbers or null, got []")


@dataclass(frozen=True, slots=True)
class TimingConfig:
    pacing: Annotated[
        str, Key("clock: absolute deadlines; replies: each cycle once every joint answered", choices=PACINGS)
    ] = "clock"
    spin_s: Annotated[
        float, Key("busy-wait this long before each deadline (0 = timer only)", "s", 0.0, 0.001)
    ] = 0.0
    replies_timeout_s: Annotated[
        float, Key("replies pacing: wall-clock wait for a cycle's replies", "s", 0.0, 60.0, lo_open=True)
    ] = 0.05
    throttle: Annotated[bool, Key("replies pacing: never run ahead of the wall clock")] = False
    rt: RtConfig = RtConfig()


def parse_timing(d: Any, path: str = "timing") -> TimingConfig:
    return load(TimingConfig, d, path)


# --- the absolute timer ------------------------------------------------------------------------------


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


_libc: Any = None


def _lib() -> Any:
    global _libc
    if _libc is None:
        _libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    return _libc


def sleep_until_ns(deadline_ns: int) -> None:
    """clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) to an absolute time.monotonic_ns() deadline;
    restarted on EINTR so a signal cannot shorten it."""
    ts = _Timespec(deadline_ns // 1_000_000_000, deadline_ns % 1_000_000_000)
    lib = _lib()
    while True:
        rc = lib.clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, ctypes.byref(ts), None)
        if rc != 4:  # EINTR
            return


class PeriodicTimer:
    """Deadlines t_k = t_0 + k T. ``wait`` sleeps to the next deadline (then spins ``spin_s``) and returns
    (k, lateness in seconds). When the caller overran, the missed deadlines are skipped, never run back to
    back, and counted: ``overruns`` (cycles that ended past the next deadline) and ``skipped`` (deadlines
    missed)."""

    def __init__(self, period_s: float, spin_s: float = 0.0) -> None:
        self.period_ns = round(period_s * 1e9)
        self.spin_ns = round(spin_s * 1e9)
        self.t0_ns = 0
        self.k = -1
        self.overruns = 0
        self.skipped = 0

    def start(self, now_ns: int | None = None) -> None:
        self.t0_ns = time.monotonic_ns() if now_ns is None else now_ns
        self.k = -1

    def deadline_ns(self, k: int) -> int:
        return self.t0_ns + k * self.period_ns

    def instant(self, k: int) -> float:
        """Now, in periods since t_0 (k + how far into or past cycle k's period): the instant a command
        sent now acts at. ``k`` itself before ``start``."""
        if not self.t0_ns:
            return float(k)
        return (time.monotonic_ns() - self.t0_ns) / self.period_ns

    def wait(self) -> tuple[int, float]:
        k = self.k + 1
        target = self.t0_ns + k * self.period_ns
        now = time.monotonic_ns()
        if now > target:
            missed = (now - target) // self.period_ns
            if missed:
                self.overruns += 1
                self.skipped += missed
                k += missed
                target += missed * self.period_ns
        else:
            wake = target - self.spin_ns
            if wake > now:
                sleep_until_ns(wake)
            if self.spin_ns:
                while time.monotonic_ns() < target:
                    pass
        self.k = k
        return k, (time.monotonic_ns() - target) * 1e-9


# --- statistics --------------------------------------------------------------------------------------

HIST_EDGES_US = (0.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0, 50000.0)


class LoopStats:
    """Wake lateness, compute time and an embedded simulated arm's time per cycle (``arm``: zero on a
    real bus; not part of ``compute``), kept in preallocated arrays: a ring of the last ``n``
    samples (for median / p99 / p99.9, computed on request, off the RT thread), histograms over
    HIST_EDGES_US (last bin open-ended), maxima and counts."""

    def __init__(self, n: int = 1 << 16) -> None:
        self.n = n
        self.lateness = np.zeros(n)
        self.compute = np.zeros(n)
        self.arm = np.zeros(n)
        self.hist_lateness = np.zeros(len(HIST_EDGES_US), dtype=np.int64)
        self.hist_compute = np.zeros(len(HIST_EDGES_US), dtype=np.int64)
        self.cycles = 0
        self.max_lateness = 0.0
        self.max_compute = 0.0
        self.max_arm = 0.0
        self._edges = list(HIST_EDGES_US)

    def record(self, lateness_s: float, compute_s: float, arm_s: float = 0.0) -> None:
        i = self.cycles % self.n
        self.lateness[i] = lateness_s
        self.compute[i] = compute_s
        self.arm[i] = arm_s
        if arm_s > self.max_arm:
            self.max_arm = arm_s
        self.hist_lateness[max(0, bisect.bisect_right(self._edges, lateness_s * 1e6) - 1)] += 1
        self.hist_compute[max(0, bisect.bisect_right(self._edges, compute_s * 1e6) - 1)] += 1
        if lateness_s > self.max_lateness:
            self.max_lateness = lateness_s
        if compute_s > self.max_compute:
            self.max_compute = compute_s
        self.cycles += 1

    def summary(self) -> dict[str, Any]:
        m = min(self.cycles, self.n)

        def pct(a: np.ndarray) -> dict[str, float]:
            if m == 0:
                return {"median_us": math.nan, "p99_us": math.nan, "p999_us": math.nan}
            x = a[:m] * 1e6
            med, p99, p999 = np.percentile(x, [50, 99, 99.9])
            return {"median_us": float(med), "p99_us": float(p99), "p999_us": float(p999)}

        return {
            "cycles": self.cycles,
            "window": m,
            "lateness": {**pct(self.lateness), "max_us": self.max_lateness * 1e6},
            "compute": {**pct(self.compute), "max_us": self.max_compute * 1e6},
            "arm": {**pct(self.arm), "max_us": self.max_arm * 1e6},
            "histogram_edges_us": list(HIST_EDGES_US),
            "histogram_lateness": self.hist_lateness.tolist(),
            "histogram_compute": self.hist_compute.tolist(),
        }
