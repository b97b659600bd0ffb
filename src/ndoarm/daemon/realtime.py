"""The loop's real-time set-up, and what the kernel granted: each configured setting applied (SCHED_FIFO,
mlockall, CPU affinity, timer slack; the garbage collector frozen), then read back from the kernel. A
grant that is missing is a warning, or with ``rt.required`` an error that names the limit to raise
(users report loops that silently ran under CFS because a unit or an SSH session lacked LimitRTPRIO)."""

from __future__ import annotations

import ctypes
import gc
import os
from pathlib import Path
from typing import Any

from ndoarm.daemon.timing import MCL_CURRENT, MCL_FUTURE, PR_SET_TIMERSLACK, RtConfig, _lib

PR_GET_TIMERSLACK = 30
_POLICIES = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}


class RealtimeNotGrantedError(RuntimeError):
    """``rt.required`` and the kernel did not grant every configured setting."""


def setup_realtime(cfg: RtConfig, log: Any) -> dict[str, str]:
    """Apply each configured RT setting to the calling thread / process; one that is not permitted is
    logged and skipped. Returns what happened to each ("ok", "off", or the error)."""
    out: dict[str, str] = {}

    def attempt(name: str, enabled: bool, fn: Any) -> None:
        if not enabled:
            out[name] = "off"
            return
        try:
            fn()
            out[name] = "ok"
        except (OSError, ValueError, AttributeError) as exc:
            out[name] = f"not permitted: {exc}"
            log.warning("rt_setup_skipped", setting=name, error=str(exc))

    def slack() -> None:
        if _lib().prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(cfg.timer_slack_ns), 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))

    def lock() -> None:
        if _lib().mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))

    attempt("timer_slack", cfg.timer_slack_ns is not None, slack)
    attempt(
        "cpu_affinity",
        cfg.cpu_affinity is not None,
        lambda: os.sched_setaffinity(0, set(cfg.cpu_affinity or ())),
    )
    attempt("mlockall", cfg.mlockall, lock)
    attempt(
        "sched_fifo",
        cfg.sched_fifo_priority is not None,
        lambda: os.sched_setscheduler(
            0,
            os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0),
            os.sched_param(cfg.sched_fifo_priority or 1),
        ),
    )
    log.info("rt_setup", **out)
    return out


def read_back() -> dict[str, Any]:
    """What this thread / process runs with, as the kernel reports it."""
    locked = 0
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmLck:"):
                locked = int(line.split()[1])
    except (OSError, ValueError, IndexError):
        locked = -1
    slack = _lib().prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
    return {
        "scheduler": _POLICIES.get(os.sched_getscheduler(0) & 0xFF, str(os.sched_getscheduler(0))),
        "priority": os.sched_getparam(0).sched_priority,
        "memlocked_kb": locked,
        "cpus": sorted(os.sched_getaffinity(0)),
        "timer_slack_ns": int(slack),
    }


def missing_grants(cfg: RtConfig, got: dict[str, Any]) -> list[str]:
    """Each configured setting the kernel did not grant, with the limit that would allow it."""
    out = []
    prio = cfg.sched_fifo_priority
    if prio is not None and (got["scheduler"] != "SCHED_FIFO" or got["priority"] != prio):
        out.append(
            f"SCHED_FIFO {prio} not granted (running {got['scheduler']} {got['priority']}): raise"
            " LimitRTPRIO in the unit (or rtprio in /etc/security/limits.conf for a login session),"
            " or grant CAP_SYS_NICE"
        )
    if cfg.mlockall and got["memlocked_kb"] == 0:
        out.append(
            "mlockall not granted (nothing locked): raise LimitMEMLOCK=infinity in the unit"
            " (or memlock in limits.conf), or grant CAP_IPC_LOCK"
        )
    if cfg.cpu_affinity is not None and sorted(cfg.cpu_affinity) != got["cpus"]:
        out.append(
            f"CPU affinity {sorted(cfg.cpu_affinity)} not granted (running on {got['cpus']}):"
            " check the CPUs exist and CPUAffinity= / cgroup cpusets allow them"
        )
    if cfg.timer_slack_ns is not None and got["timer_slack_ns"] != cfg.timer_slack_ns:
        out.append(f"timer slack {cfg.timer_slack_ns} ns not granted ({got['timer_slack_ns']} ns)")
    return out


def apply(cfg: RtConfig, log: Any) -> dict[str, Any]:
    """Set up, read back, judge: {"asked": ..., "granted": ..., "missing": [...]}. Raises
    RealtimeNotGrantedError when ``cfg.required`` and something is missing."""
    asked = setup_realtime(cfg, log)
    got = read_back()
    missing = missing_grants(cfg, got)
    if missing and cfg.required:
        for m in missing:
            log.error("rt_not_granted", error=m)
        raise RealtimeNotGrantedError("; ".join(missing))
    for m in missing:
        log.warning("rt_not_granted", error=m)
    log.info("rt_granted", **got)
    return {"asked": asked, "granted": got, "missing": missing}


def freeze_gc(enabled: bool) -> None:
    """gc.collect(), gc.freeze(), gc.disable(): no collector pauses in the loop (axol measured 516 ms)."""
    if enabled:
        gc.collect()
        gc.freeze()
        gc.disable()


def unfreeze_gc(enabled: bool) -> None:
    if enabled:
        gc.enable()
        gc.unfreeze()
