"""`make demo`: the product's main job on its embedded default, on any machine (no root, no vcan).

Starts ndod with configs/sim.yaml (the simulated arm inside the daemon's process, python-can virtual
bus), then drives it with ndoctl exactly as an operator would: enable, record, start the paper
trajectory, wait for it to finish, stop recording, print the tracking metrics and timing statistics,
and write the telemetry plots. The daemon runs in `replies` pacing throttled to real time, so a shared
machine that freezes for a moment changes nothing that is measured; its timing figures are what this
machine gave and say little about a robot PC.

The tracking error is each reply against the reference of the instant it measured (q - q_ref_meas: the
reply read in cycle k is the arm at t_{k-1}); beside it, the simulated arm's true angle against the
reference (q_true - q_ref), from the ground truth ndod writes as it exits (`ndod --ground-truth`).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent


def say(msg: str) -> None:
    sys.stdout.write(msg + "\n")
    sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    out = Path((argv or sys.argv[1:] or ["out/demo"])[0])
    out.mkdir(parents=True, exist_ok=True)
    sock = Path(tempfile.mkdtemp(prefix="ndoarm-demo-")) / "ndod.sock"
    env = {**os.environ, "NDOD_SOCKET": str(sock)}
    log = (out / "ndod.log").open("w")
    truth = (out / "truth.csv").resolve()
    t0 = time.monotonic()
    say("ndoarm demo: ndod with the simulated arm inside its process (configs/sim.yaml, virtual CAN bus);")
    say("pacing: `replies`, throttled to real time (each cycle waits for the simulated motors' replies)\n")
    daemon = subprocess.Popen(
        [str(BIN / "ndod"), "--config", "sim", "--socket", str(sock), "--ground-truth", str(truth)],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
    )

    def ctl(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        say(f"$ ndoctl {' '.join(args)}")
        p = subprocess.run([str(BIN / "ndoctl"), *args], capture_output=True, text=True, env=env)
        text = (p.stdout + p.stderr).rstrip()
        if text and "--json" not in args:
            say(text)
        if check and p.returncode != 0:
            raise RuntimeError(f"ndoctl {' '.join(args)} failed ({p.returncode}): {text}")
        return p

    def state() -> str:
        p = subprocess.run([str(BIN / "ndoctl"), "status", "--json"], capture_output=True, text=True, env=env)
        return json.loads(p.stdout)["result"]["state"] if p.returncode == 0 else "UNKNOWN"

    try:
        for _ in range(300):  # up, and every motor has answered
            if sock.exists():
                p = subprocess.run(
                    [str(BIN / "ndoctl"), "status", "--json"], capture_output=True, text=True, env=env
                )
                if p.returncode == 0 and all(
                    j["reply_age_cycles"] is not None for j in json.loads(p.stdout)["result"]["joints"]
                ):
                    break
            if daemon.poll() is not None:
                raise RuntimeError(f"ndod exited: {(out / 'ndod.log').read_text()[-1500:]}")
            time.sleep(0.1)
        ctl("status")
        ctl("enable")
        rec = (out / "telemetry.csv").resolve()
        ctl("record", "start", str(rec))
        started = json.loads(ctl("start", "paper", "--json").stdout)["result"]
        say(f"state RUNNING   trajectory paper   approach {started['approach_s']:.3f} s")
        say("(waiting for the approach, the 10 s trajectory and its stop)")
        while state() == "RUNNING":
            time.sleep(0.5)
        ctl("record", "stop")
        ctl("stats")
        stats = json.loads(ctl("stats", "--json").stdout)["result"]
        ctl("disable")
        _stop(daemon)  # ndod writes the simulated arm's ground truth as it exits
        ctl("plot", str(rec), "--out", str(out), "--truth", str(truth))
        metrics = tracking_metrics(rec, started["approach_s"], truth)
        metrics["timing"].update(arm_timing(stats))
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        say_tracking(metrics)
        tm = metrics["timing"]
        say(
            f"ndod compute per cycle: median {tm['compute_median_us']:.0f} us,"
            f" p99 {tm['compute_p99_us']:.0f} us (budget 1000)"
        )
        say(
            f"simulated arm per cycle (in ndod's process, not counted above): median"
            f" {tm['arm_median_us']:.0f} us, p99 {tm['arm_p99_us']:.0f} us"
        )
        say(f"\nwrote {out}/metrics.json, {rec.name} and plots in {out}/ ({time.monotonic() - t0:.0f} s)")
        return 0
    except RuntimeError as exc:
        say(f"demo failed: {exc}")
        return 1
    finally:
        _stop(daemon)
        log.close()


def _stop(daemon: subprocess.Popen[bytes]) -> None:
    """SIGTERM (a clean stop: zero torque, exit motor mode, the ground truth written), then wait."""
    if daemon.poll() is None:
        daemon.terminate()
    try:
        daemon.wait(10)
    except subprocess.TimeoutExpired:
        daemon.kill()
        daemon.wait()


JOINT_NAMES = ("yaw", "shoulder", "elbow")
NOTES = {  # what each figure of metrics.json measures
    "e": "q - q_ref_meas (rad): each reply (the angle the motor measured when the previous cycle's command"
    " arrived, read this cycle) against the reference of that instant; it includes the replies' rounding",
    "e_true": "q_true - q_ref (rad): the simulated arm's true angle (its ground truth, ndod --ground-truth)"
    " against the reference, at each cycle's instant: the error the arm really had",
    "windows": "max_abs / rms: over the 10 s trajectory after the approach; steady_: after its first second",
    "reply_lsb_rad": "the replies' position resolution; rounding alone gives rms reply_lsb / sqrt(12)"
    " (rounding_rms_rad)",
    "reply_minus_true_max_abs": "max |q - q_true| at the reply's instant: at most reply_lsb / 2 when a reply"
    " and its instant are paired right (the check of the pairing and of the ground truth's clock)",
}


def arm_timing(stats: dict) -> dict:
    """The embedded simulated arm's time per cycle (``ndoctl stats``' ``arm``): the arm answers inside
    ndod's sends, and ndod's ``compute`` (telemetry ``compute_us``) leaves it out."""
    a = stats["arm"]
    return {"arm_median_us": a["median_us"], "arm_p99_us": a["p99_us"], "arm_max_us": a["max_us"]}


def _stats(e: np.ndarray, tracking: np.ndarray, steady: np.ndarray, pre: str = "") -> dict[str, float]:
    ok = np.isfinite(e)  # q_ref_meas is NaN where no reference was in force at the reply's instant
    tracking, steady = tracking & ok, steady & ok
    return {
        f"{pre}max_abs_e": float(np.abs(e[tracking]).max()),
        f"{pre}rms_e": float(np.sqrt(np.mean(e[tracking] ** 2))),
        # after the first second: the rms and the 95th percentile, not one worst sample
        f"{pre}steady_rms_e": float(np.sqrt(np.mean(e[steady] ** 2))),
        f"{pre}steady_p95_abs_e": float(np.percentile(np.abs(e[steady]), 95)),
    }


def tracking_metrics(path: Path, approach_s: float, truth: Path | None = None) -> dict:
    """The tracking figures of a recording (and of the arm's ground truth, when given): NOTES says what
    each measures."""
    from ndoarm.daemon import load_config
    from ndoarm.daemon.safety import State
    from ndoarm.motor.joints import reply_lsb
    from ndoarm.telemetry import load_recording, load_truth, true_angle_at

    d = load_recording(path)
    cfg = load_config("sim")
    lsb, T = reply_lsb(cfg.joints)[0], cfg.controller.period
    run = d["state"] == int(State.RUNNING)
    t = d["t"]
    t_track = t[run][0] + approach_s  # the approach, then the 10 s trajectory, then its smooth stop
    tracking = run & (t >= t_track) & (t <= t_track + 10.0)
    steady = tracking & (t >= t_track + 1.0)
    gt = None if truth is None else load_truth(truth)
    q_true = None if gt is None else true_angle_at(gt, t)  # the arm at each cycle's instant t_k
    at_reply = None if gt is None else true_angle_at(gt, t - T)  # at t_{k-1}, the replies' instant
    joints = []
    for j, name in enumerate(JOINT_NAMES):
        m: dict = {"name": name, **_stats(d[f"q{j + 1}"] - d[f"q_ref_meas{j + 1}"], tracking, steady)}
        m |= {"reply_lsb_rad": lsb[j], "rounding_rms_rad": lsb[j] / math.sqrt(12)}
        if q_true is not None and at_reply is not None:
            m |= _stats(q_true[:, j] - d[f"q_ref{j + 1}"], tracking, steady, "true_")
            m["reply_minus_true_max_abs"] = float(np.abs(d[f"q{j + 1}"] - at_reply[:, j])[tracking].max())
        joints.append(m)
    co = d["compute_us"][np.isfinite(d["compute_us"])]
    timing = {
        "compute_median_us": float(np.median(co)),
        "compute_p99_us": float(np.percentile(co, 99)),
        "compute_max_us": float(co.max()),
        "budget_us": 1000.0,
    }
    units = {"e": "rad", "e_true": "rad", "compute": "us", "t": "s"}
    return {
        "trajectory": "paper",
        "samples": int(run.sum()),
        "units": units,
        "notes": NOTES if gt is not None else {k: v for k, v in NOTES.items() if "true" not in k},
        "joints": joints,
        "timing": timing,
    }


def say_tracking(metrics: dict) -> None:
    """The tracking table: each reply's error at its instant, and the arm's true error."""
    js = metrics["joints"]
    say("\ntracking of the paper trajectory (q_d = sin t, 10 s) on the platform arm, after the approach:")
    has_true = "true_rms_e" in js[0]
    say("e = q - q_ref_meas: each reply against the reference of the instant it measured")
    say(
        f"    (replies rounded to {js[0]['reply_lsb_rad']:.2e} rad: rms {js[0]['rounding_rms_rad']:.2e}"
        " from the rounding alone)"
    )
    if has_true:
        say(
            "e_true = q_true - q_ref: the simulated arm's true angle (its ground truth) against the reference"
        )
    say(
        f"{'joint':<8} {'max |e| (rad)':>14} {'rms e (rad)':>12} {'rms e > 1 s':>12} {'p95 |e| > 1 s':>14}"
        + (f" {'max |e_true|':>13} {'rms e_true > 1 s':>17}" if has_true else "")
    )
    for m in js:
        say(
            f"{m['name']:<8} {m['max_abs_e']:>14.2e} {m['rms_e']:>12.2e} {m['steady_rms_e']:>12.2e}"
            f" {m['steady_p95_abs_e']:>14.2e}"
            + (f" {m['true_max_abs_e']:>13.2e} {m['true_steady_rms_e']:>17.2e}" if has_true else "")
        )


if __name__ == "__main__":
    raise SystemExit(main())
