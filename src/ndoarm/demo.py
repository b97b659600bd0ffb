"""`make demo`: the product's main job on its embedded default, on any machine (no root, no vcan).

Starts ndod with configs/sim.yaml (the simulated arm inside the daemon's process, python-can virtual
bus), then drives it with ndoctl exactly as an operator would: enable, record, start the paper
trajectory, wait for it to finish, stop recording, print the tracking metrics and timing statistics,
and write the telemetry plots. The daemon runs in `replies` pacing throttled to real time, so a shared
machine that freezes for a moment changes nothing that is measured; its timing figures are what this
machine gave and say little about a robot PC.
"""

from __future__ import annotations

import json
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
    t0 = time.monotonic()
    say("ndoarm demo: ndod with the simulated arm inside its process (configs/sim.yaml, virtual CAN bus);")
    say("pacing: `replies`, throttled to real time (each cycle waits for the simulated motors' replies)\n")
    daemon = subprocess.Popen(
        [str(BIN / "ndod"), "--config", "sim", "--socket", str(sock)],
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
        ctl("plot", str(rec), "--out", str(out))
        metrics = tracking_metrics(rec, started["approach_s"])
        metrics["timing"].update(arm_timing(stats))
        (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        say("\ntracking of the paper trajectory (q_d = sin t, 10 s) on the platform arm, after the approach:")
        say(
            f"{'joint':<8} {'max |e| (rad)':>14} {'rms e (rad)':>12} {'rms e > 1 s':>12}"
            f" {'p95 |e| > 1 s':>14}"
        )
        for m in metrics["joints"]:
            say(
                f"{m['name']:<8} {m['max_abs_e']:>14.2e} {m['rms_e']:>12.2e} {m['steady_rms_e']:>12.2e}"
                f" {m['steady_p95_abs_e']:>14.2e}"
            )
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
        daemon.terminate()
        try:
            daemon.wait(10)
        except subprocess.TimeoutExpired:
            daemon.kill()
        log.close()


JOINT_NAMES = ("yaw", "shoulder", "elbow")


def arm_timing(stats: dict) -> dict:
    """The embedded simulated arm's time per cycle (``ndoctl stats``' ``arm``): the arm answers inside
    ndod's sends, and ndod's ``compute`` (telemetry ``compute_us``) leaves it out."""
    a = stats["arm"]
    return {"arm_median_us": a["median_us"], "arm_p99_us": a["p99_us"], "arm_max_us": a["max_us"]}


def tracking_metrics(path: Path, approach_s: float) -> dict:
    from ndoarm.daemon.safety import State
    from ndoarm.telemetry import load_recording

    d = load_recording(path)
    run = d["state"] == int(State.RUNNING)
    t = d["t"][run]
    t_track = t[0] + approach_s  # the approach, then the 10 s trajectory, then its smooth stop
    joints = []
    for j, name in zip((1, 2, 3), JOINT_NAMES, strict=True):
        e = (d[f"q{j}"] - d[f"q_ref{j}"])[run]
        tracking = (t >= t_track) & (t <= t_track + 10.0)
        steady = tracking & (t >= t_track + 1.0)
        joints.append(
            {
                "name": name,
                "max_abs_e": float(np.abs(e[tracking]).max()),
                "rms_e": float(np.sqrt(np.mean(e[tracking] ** 2))),
                # after the first second: the rms and the 95th percentile, not one worst sample
                "steady_rms_e": float(np.sqrt(np.mean(e[steady] ** 2))),
                "steady_p95_abs_e": float(np.percentile(np.abs(e[steady]), 95)),
            }
        )
    co = d["compute_us"][np.isfinite(d["compute_us"])]
    timing = {
        "compute_median_us": float(np.median(co)),
        "compute_p99_us": float(np.percentile(co, 99)),
        "compute_max_us": float(co.max()),
        "budget_us": 1000.0,
    }
    units = {"e": "rad", "compute": "us", "t": "s"}
    return {
        "trajectory": "paper",
        "samples": int(run.sum()),
        "units": units,
        "joints": joints,
        "timing": timing,
    }


if __name__ == "__main__":
    raise SystemExit(main())
