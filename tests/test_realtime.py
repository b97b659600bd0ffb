"""Verified real time (issue 13): after the RT setup ndod reads back what the kernel granted; with
``rt.required: true`` a missing grant is an error that withholds READY and names the limit to raise."""

from __future__ import annotations

import os
from dataclasses import replace

import can
import pytest

from ndoarm.bus import Bus
from ndoarm.config import ConfigError
from ndoarm.daemon import Daemon, load_config
from ndoarm.daemon.main import SystemdHooks
from ndoarm.daemon.realtime import RealtimeNotGrantedError, missing_grants, read_back
from ndoarm.daemon.safety import State
from ndoarm.daemon.timing import RtConfig, parse_timing
from ndoarm.logs import setup as setup_logs
from ndoarm.motor.dbcgen import codec_for_config

from .conftest import CONFIGS

LOG = setup_logs("error", json=True)


class FakeNotifier:
    def __init__(self) -> None:
        self.sent: list[str] = []
        self.watchdog_interval_s = None

    def ready(self, status: str = "") -> None:
        self.sent.append("READY=1")

    def status(self, s: str) -> None:
        self.sent.append(f"STATUS={s}")

    def watchdog(self) -> None:
        self.sent.append("WATCHDOG=1")


def test_a_missing_sched_fifo_grant_with_rt_required_withholds_ready(monkeypatch):
    def refuse(*_a):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    cfg = load_config(CONFIGS / "platform.yaml")
    rt = RtConfig(sched_fifo_priority=50, required=True, gc_freeze=False)
    cfg = replace(cfg, timing=replace(cfg.timing, pacing="clock", rt=rt))
    bus = Bus.open("virtual", "rt-test")
    d = Daemon(cfg, bus, codec_for_config(CONFIGS / "platform.yaml", cfg.joints), LOG)
    n = FakeNotifier()
    d.on_cycle = SystemdHooks(n)  # type: ignore[arg-type]
    try:
        with pytest.raises(RealtimeNotGrantedError, match=r"SCHED_FIFO 50 not granted .*LimitRTPRIO"):
            d.run(max_cycles=100)
    finally:
        bus.shutdown()
    assert "READY=1" not in n.sent and d.stats.cycles == 0


def test_without_rt_required_a_missing_grant_is_a_warning_and_a_status_field(monkeypatch):
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: (_ for _ in ()).throw(PermissionError(1, "no")))
    cfg = load_config(CONFIGS / "platform.yaml")
    rt = RtConfig(sched_fifo_priority=50, required=False, gc_freeze=False)
    cfg = replace(cfg, timing=replace(cfg.timing, pacing="clock", rt=rt))
    bus = Bus.open("virtual", "rt-test2")
    d = Daemon(cfg, bus, codec_for_config(CONFIGS / "platform.yaml", cfg.joints), LOG)
    try:
        d.run(max_cycles=20)
    finally:
        bus.shutdown()
    st = d.status()
    assert st["rt"]["missing"] and st["rt"]["missing"][0].startswith("SCHED_FIFO 50 not granted")
    assert st["rt"]["granted"]["scheduler"] != "SCHED_FIFO"


def test_read_back_reports_what_the_kernel_granted():
    got = read_back()
    assert set(got) >= {"scheduler", "priority", "memlocked_kb", "cpus", "timer_slack_ns"}
    assert got["scheduler"] == {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO"}.get(
        os.sched_getscheduler(0), got["scheduler"]
    )
    asked = RtConfig(sched_fifo_priority=None, mlockall=False, cpu_affinity=None, timer_slack_ns=None)
    assert missing_grants(asked, got) == []
    wrong = RtConfig(mlockall=True, cpu_affinity=(99,), timer_slack_ns=None)
    msgs = missing_grants(wrong, {**got, "memlocked_kb": 0})
    assert any("mlockall not granted" in m and "LimitMEMLOCK" in m for m in msgs)
    assert any("CPU affinity [99] not granted" in m for m in msgs)


def test_rt_required_is_a_boolean():
    assert parse_timing({"rt": {"required": True}}).rt.required is True
    with pytest.raises(ConfigError, match=r"timing\.rt\.required: expected true or false"):
        parse_timing({"rt": {"required": "yes"}})


def test_can0_requires_its_real_time_grants():
    from ndoarm.config import load_yaml

    assert load_yaml(CONFIGS / "can0.yaml")["timing"]["rt"]["required"] is True
    assert can.__version__  # python-can is the bus behind it


def test_the_watchdog_is_not_fed_by_a_cycle_that_overran_in_the_embedded_arm():
    """Review finding: compute no longer holds the embedded arm's time, so a cycle that overran only
    because of the arm fed the watchdog; the hook counts both."""
    from types import SimpleNamespace

    n = FakeNotifier()
    n.watchdog_interval_s = 0.5  # type: ignore[assignment]
    now = [10.0]
    hooks = SystemdHooks(n, clock=lambda: now[0])  # type: ignore[arg-type]
    d = SimpleNamespace(
        have=[True] * 3, state=State.HOLD, fault_reason="", compute=0.3e-3, arm=0.8e-3, T=1e-3
    )
    hooks(d)  # type: ignore[arg-type]
    assert "WATCHDOG=1" not in n.sent  # 1.1 ms of a 1 ms period
    d.arm = 2e-4
    now[0] += 1.0
    hooks(d)  # type: ignore[arg-type]
    assert n.sent.count("WATCHDOG=1") == 1
