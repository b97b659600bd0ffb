"""Streaming setpoints over the socket: another process streams at 100 Hz (wall clock; ndod paced to real
time), sends one setpoint outside the limits (refused, the motion goes on), stops mid-motion; the
reference decelerates to rest without a lunge and the daemon holds."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import numpy as np

from ndoarm.client import Arm
from ndoarm.daemon.safety import State

from .support import Ndod

STREAMER = r"""
import json, math, sys, time
from ndoarm.client import Arm, ArmError
arm = Arm(sys.argv[1]).connect()
q0 = arm.stream_begin()["from_q"]
t0, i, refused, last = time.monotonic(), 0, None, None
while True:
    i += 1
    time.sleep(max(0.0, t0 + i / 100.0 - time.monotonic()))
    t = i / 100.0
    if t > 0.5:
        break  # stop mid-motion: the cosine is at its fastest
    x = 0.15 * (1.0 - math.cos(2.0 * math.pi * 0.5 * t))
    last = [q0[0] + x, q0[1] + 0.5 * x, q0[2] + x]
    arm.setpoint(last)
    if i == 20:
        try:
            arm.setpoint([q0[0] + x, 5.0, q0[2] + x])
        except ArmError as e:
            refused = [e.code, e.message]
print(json.dumps({"sent": i - 1, "refused": refused, "last": last, "state": arm.status()["state"]}))
"""


class Recorder:
    """The daemon's telemetry rows, read in a thread until ``stop``."""

    def __init__(self, sock, timeout: float = 10.0) -> None:
        self.rows: list[np.ndarray] = []
        self.done = threading.Event()
        self.sock, self.timeout = sock, timeout
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self) -> None:
        for batch, _ in Arm(self.sock, timeout=self.timeout).telemetry_batches():
            self.rows.append(batch)
            if self.done.is_set():
                return

    def stop(self) -> np.ndarray:
        self.done.set()
        self.th.join(self.timeout)
        return np.concatenate(self.rows)


def run_streamer(script: str, sock, timeout: float) -> dict:
    p = subprocess.run(
        [sys.executable, "-c", script, str(sock)], capture_output=True, text=True, timeout=timeout
    )
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def check_stopped_stream(r: np.ndarray, out: dict, hold_q: list[float]) -> tuple[float, float, float]:
    """The stream's 50 setpoints and its refusal, then a smooth stop to rest near the last setpoint:
    (qd_ref when the stream stopped, peak deceleration, drift past the last setpoint)."""
    assert out["sent"] == 50 and out["state"] == "STREAMING", out  # the refusal did not end the stream
    assert (
        out["refused"][0] == "refused"
        and "joint 1 setpoint +5.0000 rad outside its limits" in out["refused"][1]
    )
    state, q_ref, qd_ref, q = r[:, 2], r[:, 11], r[:, 14], r[:, 5]
    streaming = state == int(State.STREAMING)
    assert streaming.sum() > 400 and (state == int(State.STOPPING)).any()
    after = np.nonzero(streaming)[0][-1]
    acc = float(np.abs(np.diff(qd_ref[after - 5 :])).max() / 1e-3)
    drift = abs(hold_q[0] - out["last"][0])
    assert acc <= 50.0 + 1e-6  # decelerated within streaming.max_accel: no lunge
    assert abs(qd_ref[-1]) < 1e-9 and abs(qd_ref[after]) > 0.1  # it was moving when the stream stopped
    assert drift < abs(qd_ref[after]) * (0.1 + 0.2 / 2) + 0.02  # |qd| (holdover_s + stop_time_s / 2)
    assert np.abs(q - q_ref)[streaming].max() < 0.02
    return float(qd_ref[after]), acc, drift


def test_a_stream_from_another_process_stops_smoothly_and_a_bad_setpoint_is_refused(tmp_path):
    d = Ndod(tmp_path, throttle=True)
    try:
        with Arm(d.sock) as arm:
            arm.enable()
            rec = Recorder(d.sock)
            out = run_streamer(STREAMER, d.sock, 60)
            st = arm.wait_state("HOLD", timeout=30)
            rows = rec.stop()
    finally:
        d.stop()
    check_stopped_stream(rows, out, st["hold_q"])
