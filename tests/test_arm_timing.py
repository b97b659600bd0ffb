"""Issue 25 item 2: ndod's compute per cycle and the embedded simulated arm's time, reported apart (the
arm answers inside the daemon's sends, so its work used to be counted as ndod's). The clock is a fake
one that the fake work advances: the figures are exact, not timed."""

from __future__ import annotations

import itertools
import types

import pytest

from ndoarm.daemon import pacing as pacing_mod
from ndoarm.daemon.pacing import Pacing
from ndoarm.daemon.timing import LoopStats
from ndoarm.sim import embedded as embedded_mod
from ndoarm.sim.embedded import EmbeddedBus

_chan = itertools.count()
ARM_US, OWN_US = 300.0, 50.0


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def perf_counter(self) -> float:
        return self.t


@pytest.fixture
def clock(monkeypatch):
    c = Clock()
    fake = types.SimpleNamespace(perf_counter=c.perf_counter)
    monkeypatch.setattr(pacing_mod, "time", fake)
    monkeypatch.setattr(embedded_mod, "time", fake)
    return c


class SlowArm:
    """A simulated arm whose every answer takes ARM_US of the clock."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock

    def pump(self, timeout: float) -> int:
        self.clock.t += ARM_US * 1e-6
        return 0


class Loop(Pacing):
    """The loop's timing around a cycle that does OWN_US of its own work and sends three frames."""

    def __init__(self, bus: EmbeddedBus, clock: Clock) -> None:
        self.bus, self.T, self.stats, self.on_cycle, self.fake = bus, 1e-3, LoopStats(8), None, clock

    def clock(self) -> float:
        return 0.0

    def cycle(self, wall: float) -> None:
        self.fake.t += 0.8 * OWN_US * 1e-6
        for i in range(3):
            self.bus.send(i + 1, bytes(8))
        self.fake.t += 0.2 * OWN_US * 1e-6


def test_the_embedded_arms_time_is_reported_apart_from_ndods_compute(clock):
    bus = EmbeddedBus(f"armtiming{next(_chan)}", lambda _bus: SlowArm(clock))
    try:
        loop = Loop(bus, clock)
        for k in range(5):
            loop._step(k, 0.0, None, None)
        s = loop.stats.summary()
        assert s["compute"]["median_us"] == pytest.approx(OWN_US)
        assert s["compute"]["max_us"] == pytest.approx(OWN_US)
        assert s["arm"]["median_us"] == pytest.approx(3 * ARM_US)
        assert bus.arm_s == pytest.approx(5 * 3 * ARM_US * 1e-6)
    finally:
        bus.shutdown()


def test_a_real_bus_reports_no_arm_time():
    s = LoopStats(4)
    s.record(1e-6, 2e-5)
    assert s.summary()["arm"]["median_us"] == 0.0 and s.summary()["arm"]["max_us"] == 0.0
