"""HIL: the paper's platform experiment redone over the bus (docs/controller.md 5.5): NDO-BGFTSMC and
NDO-LSMC track the paper trajectory on the platform arm (ndo-simarm, lockstep, vcan0), recorded by
ndoctl and judged by the offline simulator's metrics; then a contact injected mid-motion on the
NDO-BGFTSMC run (sim.inject_id, op 5) ends it in a contact FAULT.

The two runs are made once (the ``experiment`` fixture: in an emulated guest one run of the paper
trajectory is five minutes or more) and several tests read them: the table against NDO-LSMC, the
arm's ground truth, a whole trajectory run to HOLD with no fault and no rejected frame, the contact, and
a second daemon on the same bus refused."""

from __future__ import annotations

import json

import can
import numpy as np
import pytest

from ndoarm.offline.metrics import metrics
from ndoarm.offline.recording import trace_from_recording
from ndoarm.offline.response import mse_after, reversal
from ndoarm.sim.inject import OP_CONTACT, make_inject
from ndoarm.telemetry import load_recording

from .conftest import ACCEL, SLOW, T_START, Hil

RUN_TIMEOUT = 1800.0 if SLOW else 120.0
INJECT_ID = 0x1F0ADA00
CONTACT_AT = 9.4  # s of the trajectory: qd_d = cos 9.4 = -1.0 rad/s, mid-motion
JUDGED = (0.0, 9.3)  # the metrics' window, before the contact
POSITION_LSB = 25.0 / 65535  # one 16-bit position step of the platform's motors (+-12.5 rad)


def _print(*a: object) -> None:
    print(*a, flush=True)


def _events(proc, name: str) -> list[dict]:
    lines = (json.loads(x) for x in proc.text().splitlines() if x.startswith("{"))
    return [e for e in lines if e.get("event") == name]


def _second_daemon(hil, cfg) -> tuple[int | None, str]:
    """A second ndod on the bus the first one commands: its exit code and log."""
    second = hil.ndod(cfg, sock=hil.sockdir / "second.sock", name="ndod2", wait=False)
    hil.wait_for(lambda: not second.alive(), "the second ndod to give up", T_START)
    return second.p.returncode, second.text()


def _truth_error(truth_csv, d: dict, t0: float, t1: float) -> dict[str, list[float]]:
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


def _run(hil, controller: str, contact: bool) -> dict:
    top = f"controller: {{name: {controller}" + (", contact: {enabled: true}}\n" if contact else "}\n")
    cfg = hil.config(f"  inject_id: {INJECT_ID}\n", top=top)
    truth = hil.tmp / f"truth-{controller}.csv"
    sim = hil.simarm(cfg, "--ground-truth", str(truth), truth=False)
    nd = hil.ndod(cfg)
    out: dict = {}
    if contact:  # the first run: a second daemon on this bus sees the first one's commands
        out["second"] = _second_daemon(hil, cfg)
    hil.ctl("enable")
    rec = hil.tmp / f"{controller}.csv"
    hil.ctl("record", "start", str(rec))
    res = json.loads(hil.ctl("start", "paper", "--json").stdout)["result"]
    st = hil.status()
    t_track = st["t"] + res["approach_s"]  # at most a few cycles late: start answered, then status
    if contact:
        hil.wait_for(lambda: hil.status()["t"] >= t_track + CONTACT_AT, "mid-motion", RUN_TIMEOUT)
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
    stats = json.loads(hil.ctl("stats", "--json").stdout)["result"]
    out["sim_exit"] = sim.stop()
    nd.stop()
    d = load_recording(rec)
    run = d["state"] == 2  # RUNNING
    t_track = d["t"][run][0] + res["approach_s"]  # exact, from the recording
    out.update(_truth_error(truth, d, t_track + 1.0, t_track + JUDGED[1]))
    out["tracked_s"] = float(d["t"][run][-1] - t_track)
    tr = trace_from_recording(d, controller, t_track + JUDGED[0], t_track + JUDGED[1], 1e-3)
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


@pytest.fixture(scope="module")
def experiment(tmp_path_factory) -> dict:
    hil = Hil(tmp_path_factory.mktemp("platform"))
    try:
        return {c: _run(hil, c, contact=c == "ndo-bgftsmc") for c in ("ndo-bgftsmc", "ndo-lsmc")}
    finally:
        hil.close()


def test_a_second_daemon_on_the_bus_is_refused(experiment):
    code, log = experiment["ndo-bgftsmc"]["second"]
    assert code == 5 and "another_controller" in log, (code, log[-1500:])


def test_the_arm_itself_tracks_the_reference_and_replies_are_one_period_old(experiment):
    """The simulated arm's ground truth (not the replies): its true angles followed the reference, and
    every reply the daemon recorded is the true angle one period before, within half a position LSB:
    the one-sample-old, quantized feedback that the prediction (8g) and the cells (8h) are built on."""
    for c, m in experiment.items():
        _print(f"HIL ({ACCEL}) {c}: max |q_true - q_ref| over [1, 9.3] s {m['truth_max_e']} rad")
        _print(f"HIL ({ACCEL}) {c}: max |q_reply(t) - q_true(t - T)| {m['reply_vs_truth']} rad")
        assert max(m["truth_max_e"]) < 0.01, (c, m["truth_max_e"])
        assert max(m["reply_vs_truth"]) <= 0.5 * POSITION_LSB + 1e-6, (c, m["reply_vs_truth"])


def test_a_whole_trajectory_runs_to_hold_with_no_fault(experiment):
    m = experiment["ndo-lsmc"]
    assert m["tracked_s"] >= 10.0 - 2e-3, m["tracked_s"]  # the paper trajectory's 10 s, then HOLD
    assert m["faults"] == 0 and m["rejected"] == 0 and m["sim_exit"] == 0, m


def test_the_platform_experiment_over_the_bus(experiment):
    got = experiment
    f = lambda v, fmt: " / ".join(format(x, fmt) for x in v)  # noqa: E731
    _print(f"HIL ({ACCEL}) platform experiment over vcan0, t in [1, 9.3] s of the paper trajectory:")
    _print("| controller | MSE after 1 s (rad^2) | reversal response (ms) | glitch (mrad) | TV (N m/s) |")
    for c, m in got.items():
        _print(
            f"| {c} | {f(m['mse_after_1s'], '.2e')} | {f(m['response_ms'], '.0f')} "
            f"| {f(m['glitch_mrad'], '.2f')} | {f(m['torque_tv'], '.1f')} |"
        )
    b, lsmc = got["ndo-bgftsmc"], got["ndo-lsmc"]
    red = [(o - r) / o * 100 for r, o in zip(b["mse_after_1s"], lsmc["mse_after_1s"], strict=True)]
    _print(f"HIL: NDO-BGFTSMC lowers NDO-LSMC's MSE after 1 s by {f(red, '.0f')} % (paper: 55 %)")
    # the replies' MSE holds their rounding (LSB^2 / 12 = 1.21e-8 rad^2 a joint); the arm's truth does not
    for c, m in got.items():
        _print(f"HIL ({ACCEL}) {c}: true MSE after 1 s {f(m['truth_mse'], '.2e')} rad^2; replies against the")
        _print(
            f"  truth one period before: mean square {f(m['reply_vs_truth_ms'], '.3e')} (LSB^2/12 "
            f"{POSITION_LSB**2 / 12:.3e})"
        )
    red = [(o - r) / o * 100 for r, o in zip(b["truth_mse"], lsmc["truth_mse"], strict=True)]
    _print(f"HIL: by the arm's true angles, NDO-BGFTSMC lowers NDO-LSMC's MSE after 1 s by {f(red, '.0f')} %")
    assert all(r < o for r, o in zip(b["truth_mse"], lsmc["truth_mse"], strict=True)), got
    _print(f"HIL: contact -> {b['fault']}")
    assert all(m["max_e"] < 0.01 for m in got.values()), got
    assert all(r < o for r, o in zip(b["mse_after_1s"], lsmc["mse_after_1s"], strict=True)), got
    assert all(x <= 1e-7 for x in b["mse_after_1s"]), b
    assert b["fault"].startswith("contact: joint 1 (shoulder)"), b["fault"]
    assert b["t_inject"] >= b["t_track"] + CONTACT_AT - 0.005, b  # mid-motion, as meant
    assert b["fault_t"] >= b["t_inject"], b  # no false contact before it
    _print(f"HIL: the contact FAULT {b['cycles']} cycles after the arm took it")
    assert b["cycles"] <= 20, b
