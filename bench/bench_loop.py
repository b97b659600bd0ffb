"""The daemon's loop in `clock` pacing against the simulated arm (a realtime ndo-simarm in a thread of
this process, on python-can's virtual bus), for N cycles in HOLD (controller running), three ways in one
run: the absolute timer alone, the timer with a 150 us spin tail, and a naive `sleep(period)` loop doing
the same cycle. Prints wake lateness, compute time, overruns / skipped deadlines and the achieved rate.
Figures, not pass/fail: this machine's hypervisor freezes whole for 5-190 ms now and then.

Targets (issue 5): 1000.0 Hz achieved with every overrun counted and skipped; median lateness
<= 100 us (timer) and <= 5 us (spin tail); whole-cycle compute <= 40 us median.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import can
import numpy as np

from ndoarm.bus import Bus
from ndoarm.daemon import Daemon, load_config
from ndoarm.logs import setup as setup_logs
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.sim.config import SimConfig
from ndoarm.sim.server import SimArm

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "platform.yaml"
LOG = setup_logs("error", json=True)


def rig(chan: str, spin: float):
    cfg = load_config(CONFIG)
    cfg = replace(cfg, timing=replace(cfg.timing, pacing="clock", spin_s=spin))
    # the simulated arm may sag in the wall-clock stalls of this machine; widen what a stall may cost
    cfg = replace(cfg, safety=replace(cfg.safety, max_reply_age_s=1.0, max_missed_replies=50))
    sim_bus = can.Bus(interface="virtual", channel=chan)
    sim = SimArm(
        cfg.arm, cfg.joints, codec_for_config(CONFIG, cfg.joints), SimConfig(pace="realtime"), sim_bus
    )
    stop = threading.Event()
    th = threading.Thread(target=sim.serve_forever, args=(stop,), daemon=True)
    th.start()
    bus = Bus.open("virtual", chan)
    d = Daemon(cfg, bus, codec_for_config(CONFIG, cfg.joints), LOG, pacing="clock")
    return d, (stop, th, sim_bus, bus)


def close(parts) -> None:
    stop, th, sim_bus, bus = parts
    stop.set()
    th.join(5)
    sim_bus.shutdown()
    bus.shutdown()


def enable_in_background(d: Daemon) -> None:
    def go() -> None:
        while not (d.running and all(d.have)):
            time.sleep(0.01)
        d.enable()

    threading.Thread(target=go, daemon=True).start()


def timed(n: int, spin: float, chan: str) -> dict:
    d, parts = rig(chan, spin)
    enable_in_background(d)
    try:
        d.run(max_cycles=n)
    finally:
        close(parts)
    s = d.stats_summary()
    return {
        "late_med": s["lateness"]["median_us"],
        "late_p99": s["lateness"]["p99_us"],
        "comp_med": s["compute"]["median_us"],
        "comp_p99": s["compute"]["p99_us"],
        "overruns": s["overruns"],
        "skipped": s["skipped_cycles"],
        "rate": s["achieved_rate_hz"],
        "cycles": s["cycles"],
        "faults": s["faults"],
        "fault_reason": d.fault_reason,
    }


def naive(n: int, chan: str) -> dict:
    d, parts = rig(chan, 0.0)
    enable_in_background(d)
    d.running = True
    T = d.T
    late, comp = np.zeros(n), np.zeros(n)
    t_start = time.monotonic()
    extra = 0  # the cycles run while the enable goes through: each a cycle of its own (k advances)
    try:
        for k in range(n):
            if k == 10:  # let the enable request through
                while d.state.name == "IDLE" and time.monotonic() - t_start < 5:
                    d.k = k + extra
                    extra += 1
                    d.cycle(time.monotonic())
                    time.sleep(T)
            t0 = time.perf_counter()
            late[k] = (time.monotonic() - (t_start + k * T)) * 1e6
            d.k = k + extra
            d.cycle(time.monotonic())
            comp[k] = (time.perf_counter() - t0) * 1e6
            time.sleep(T)
    finally:
        wall = time.monotonic() - t_start
        d.running = False
        close(parts)
    return {
        "late_med": float("nan"),
        "late_p99": float("nan"),
        "comp_med": float(np.median(comp)),
        "comp_p99": float(np.percentile(comp, 99)),
        "overruns": 0,
        "skipped": 0,
        "rate": n / wall,
        "cycles": n,
        "faults": d.safety.counters.faults,
    }


class _CannedBus:
    """A bus that always has one reply per joint waiting: the daemon's cycle alone, no other thread."""

    def __init__(self, frames: list[can.Message]) -> None:
        from ndoarm.bus import BusCounters

        self.frames = frames
        self.counters = BusCounters()
        self.inbox: list[can.Message] = []
        self.truncated = False
        self.state = "error-active"

    @staticmethod
    def stamp(msg: can.Message) -> float:
        return math.inf  # canned replies always answer the last command

    @staticmethod
    def now() -> float:
        return 0.0

    def drain(self) -> list[can.Message]:
        return list(self.frames)

    def send(self, arbitration_id: int, data: bytes) -> bool:
        self.counters.sent += 1
        return True

    def purge(self) -> int:
        return 0

    def wait(self, timeout: float) -> None:
        return None


def isolated(n: int) -> dict:
    """Whole-cycle compute in HOLD with canned replies (no simulated arm competing for the GIL)."""
    cfg = load_config(CONFIG)
    codec = codec_for_config(CONFIG, cfg.joints)
    frames = [
        can.Message(arbitration_id=a, data=d, is_extended_id=False)
        for a, d in (
            codec.motor.encode_reply(i, 0.01 * i, 0.0, 0.0, 30.0, 1 if i == 2 else 0) for i in range(3)
        )
    ]
    d = Daemon(cfg, _CannedBus(frames), codec, LOG, pacing="replies")
    d.cycle(0.0)
    d.running = True
    threading.Thread(target=d.enable, daemon=True).start()
    k0 = 1
    while d.state.name != "HOLD":
        d.k = k0  # every cycle a cycle of its own
        k0 += 1
        d.cycle(k0 * 1e-3)
    comp = np.zeros(n)
    for k in range(n):
        t0 = time.perf_counter()
        d.k = k0 + k
        d.cycle((k0 + k) * 1e-3)
        comp[k] = (time.perf_counter() - t0) * 1e6
    d.running = False
    nan = float("nan")
    return {
        "late_med": nan,
        "late_p99": nan,
        "comp_med": float(np.median(comp)),
        "comp_p99": float(np.percentile(comp, 99)),
        "overruns": 0,
        "skipped": 0,
        "rate": nan,
        "cycles": n,
        "faults": d.safety.counters.faults,
    }


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    rows = [
        ("absolute timer", timed(n, 0.0, "bench-a")),
        ("timer + 150 us spin", timed(n, 150e-6, "bench-b")),
        ("naive sleep(period)", naive(n, "bench-c")),
        ("cycle alone (canned)", isolated(n)),
    ]
    print(f"ndod loop, clock pacing, {n} cycles in HOLD against the simulated arm (same process)")
    cols = ("late med", "late p99", "comp med", "comp p99", "overruns")
    hdr = f"{'loop':<21} " + " ".join(f"{c:>9}" for c in cols) + f" {'skipped':>8} {'rate Hz':>8}"
    print(hdr + "  faults")
    for name, r in rows:
        vals = " ".join(f"{r[c]:>9.1f}" for c in ("late_med", "late_p99", "comp_med", "comp_p99"))
        rate = float("nan") if r["rate"] is None else r["rate"]
        print(f"{name:<21} {vals} {r['overruns']:>9d} {r['skipped']:>8d} {rate:>8.1f}  {r['faults']}")
    print("(us; rate = deadlines, run or skipped, per wall second of the loop; naive: cycles per second;")
    print(" the first three share the process and the GIL with the simulated arm: its work lands in 'comp')")
    for name, r in rows:
        if r.get("fault_reason"):
            print(f"{name}: fault: {r['fault_reason']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
