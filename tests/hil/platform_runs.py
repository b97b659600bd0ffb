"""The platform arm tracking the paper trajectory over the bus (ndo-simarm in lockstep, ndod, ndoctl as
processes on vcan0), recorded by ndoctl and judged by the offline simulator's metrics: shared by the gate's
short run (test_hil_platform.py) and the full experiment of `make hil-full` (test_hil_experiment.py)."""

from __future__ import annotations

import json
from dataclasses import dataclass

import can
import numpy as np

from ndoarm.offline.metrics import metrics
from ndoarm.offline.recording import trace_from_recording
from ndoarm.offline.response import mse_after, reversal
from ndoarm.sim.inject import OP_CONTACT, make_inject
from ndoarm.telemetry import load_recording

from .conftest import SLOW, T_START, Hil

RUN_TIMEOUT = 1800.0 if SLOW else 120.0
INJECT_ID = 0x1F0ADA00
POSITION_LSB = 25.0 / 65535  # one 16-bit position step of the platform's motors (+-12.5 rad)


@dataclass(frozen=True)
class Plan:
    """One run: the paper trajectory (q_d = sin t) cut to ``duration`` s, judged over ``judged`` s of it,
    and, if ``contact_at`` is set, a contact injected on joint 1 at that time of the trajectory."""

    duration: float
    judged: tuple[float, float]
    contact_at: float | None = None


def _events(proc, name: str) -> list[dict]:
    lines = (json.loads(x) for x in proc.text().splitlines() if x.startswith("{"))
    return [e for e in lines if e.get("event") == name]


def second_daemon(hil: Hil, cfg) -> tuple[int | None, str]:
    """A second ndod on the bus the first one commands: its exit code and log."""
    second = hil.ndod(cfg, sock=hil.sockdir / "second.sock", name="ndod2", wait=False)
    hil.wait_for(lambda: not second.alive(), "the second ndod to give up", T_START)
    return second.p.returncode, second.text()


def _stop_then_disable(hil: Hil) -> dict:
    """Start, stop mid-motion, disable: the states each verb answered and the states reached."""
    res = json.loads(hil.ctl("start", "paper", "--json").stdout)["result"]
    t0 = hil.status()["t"] + res["approach_s"]
    hil.wait_for(lambda: hil.status()["t"] >= t0 + 0.3, "0.3 s into the trajectory", RUN_TIMEOUT)
    stopped = json.loads(hil.ctl("stop", "--json").stdout)["result"]
    held = hil.wait_state("HOLD", RUN_TIMEOUT)
    disabled = json.loads(hil.ctl("disable", "--json").stdout)["result"]
    idle = hil.wait_state("IDLE", RUN_TIMEOUT)
    return {
        "stop_answered": stopped["state"],
        "held": held["state"],
        "disable_answered": disabled["state"],
        "idle_tau": [j["tau"] for j in idle["joints"]],
    }


def truth_error(truth_csv, d: dict, t0: float, t1: float) -> dict[str, list[float]]:
    """Over [t0, t1] of the daemon's clock, per joint: the arm's true angles against the reference (max
    |q_true - q_ref| and its mean square), and each reply against the true angle one period before
    (max |q_reply(t_k) - q_true(t_k - T)| and its mean square: each reply is the true state one period
    old, rounded to its cell). The lockstep arm's clock is the daemon's."""
    truth = np.genfromtxt(truth_csv, delimiter=",", names=True)
    ts = truth["t"]
    sel = (ts >= t0) & (ts <= t1)
    rows = (d["t"] >= t0) & (d["t"] <= t1)
    track = [truth[f"q{j}"][sel] - np.interp(ts[sel], d["t"], d[f"q_ref{j}"]) for j in (1, 2, 3)]
    old = [d[f"q{j}"][rows] - np.interp(d["t"][rows] - 1e-3, ts, truth[f"q{j}"]) for j in (1, 2, 3)]
    return {
        "truth_max_e": [float(np.abs(e).max()) for e in track],
        "truth_mse": [float((e**2).mean()) for e in track],
        "reply_vs_truth": [float(np.abs(e).max()) for e in old],
        "reply_vs_truth_ms": [float((e**2).mean()) for e in old],
    }


def run(hil: Hil, controller: str, plan: Plan, *, second: bool = False, then_stop: bool = False) -> dict:
    """One daemon and one arm: enable, record, start ``paper``; to HOLD, or to the contact's FAULT (the
    daemon's contact detection is on when the plan injects one). ``second``: first check that a second
    daemon on this bus is refused. ``then_stop``: after HOLD, start ``paper`` again, `ndoctl stop` it
    0.3 s into the trajectory, moving at ~1 rad/s (to HOLD through STOPPING), then `ndoctl disable`
    (to IDLE)."""
    contact_on = plan.contact_at is not None
    top = f"controller: {{name: {controller}" + (", contact: {enabled: true}}\n" if contact_on else "}\n")
    top += f"trajectories: {{paper_duration_s: {plan.duration}}}\n"
    cfg = hil.config(f"  inject_id: {INJECT_ID}\n", top=top)
    truth = hil.tmp / f"truth-{controller}-{plan.contact_at}.csv"
    sim = hil.simarm(cfg, "--ground-truth", str(truth), truth=False)
    nd = hil.ndod(cfg)
    out: dict = {}
    if second:
        out["second"] = second_daemon(hil, cfg)
    hil.ctl("enable")
    rec = hil.tmp / f"{controller}-{plan.contact_at}.csv"
    hil.ctl("record", "start", str(rec))
    res = json.loads(hil.ctl("start", "paper", "--json").stdout)["result"]
    st = hil.status()
    t_track = st["t"] + res["approach_s"]  # at most a few cycles late: start answered, then status
    if plan.contact_at is not None:
        at = plan.contact_at
        hil.wait_for(lambda: hil.status()["t"] >= t_track + at, "mid-motion", RUN_TIMEOUT)
        hil.bus.send(
            can.Message(arbitration_id=INJECT_ID, is_extended_id=True, data=make_inject(OP_CONTACT, 1, 0.25))
        )
        st = hil.wait_state("FAULT", RUN_TIMEOUT)
        out["fault"], out["fault_t"] = st["fault"], st["fault_k"] * 1e-3
        # when the arm took the contact, on its clock (the daemon's); the first reply that can show it is
        # read two cycles later (one period of motion, one of reply age)
        t_inj = next(e["t"] for e in _events(sim, "simarm_inject") if e["op"] == OP_CONTACT)
        out["cycles"] = st["fault_k"] - round(t_inj / 1e-3)
        out["t_inject"] = t_inj
    else:
        hil.wait_state("HOLD", RUN_TIMEOUT)
    hil.ctl("record", "stop")
    if then_stop:
        out["stop"] = _stop_then_disable(hil)
    stats = hil.stats()
    out["feedback"] = stats["feedback"]  # stale cycles and replies: what a failure report needs first
    out["sim_exit"] = sim.stop()
    nd.stop()
    d = load_recording(rec)
    running = d["state"] == 2  # RUNNING
    t_track = d["t"][running][0] + res["approach_s"]  # exact, from the recording
    j0, j1 = plan.judged
    out.update(truth_error(truth, d, t_track + max(j0, 1.0), t_track + j1))
    out["tracked_s"] = float(d["t"][running][-1] - t_track)
    if "fault_t" in out:  # what the shoulder's estimate did over the 30 ms before the fault, for a report
        near = (d["t"] >= out["fault_t"] - 0.03) & (d["t"] <= out["fault_t"])
        cols = ("dhat2", "qd2", "qd_ref2")
        out["before_fault"] = {c: [round(float(x), 4) for x in d[c][near]] for c in cols}
    tr = trace_from_recording(d, controller, t_track + j0, t_track + j1, 1e-3)
    rev = reversal(tr)
    out.update(
        mse_after_1s=mse_after(tr),
        torque_tv=metrics(tr)["torque_tv"],
        response_ms=rev["reversal_response_ms"],
        glitch_mrad=rev["reversal_glitch_mrad"],
        max_e=float(abs(tr.q - tr.q_ref)[tr.t >= 1.0].max()),
        faults=stats["faults"],
        rejected=sum(stats["rejected_frames"].values()),
        t_track=t_track,
    )
    return out
