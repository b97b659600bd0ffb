"""HIL, streaming setpoints over vcan (issue 14): a client process streams a motion paced by the daemon's
own clock (10 ms of loop time apart, so an emulated guest's speed changes nothing measured), sends one
setpoint outside the limits (refused, the motion goes on), then stops mid-motion: the reference
decelerates to rest within streaming.max_accel and the daemon holds, near the last setpoint."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import numpy as np

from ndoarm.client import Arm

from .conftest import ACCEL, SLOW

WAIT = 1800.0 if SLOW else 120.0
STREAMING, STOPPING = 6, 3
STREAMER = r"""
import json, math, sys, time
from ndoarm.client import Arm, ArmError
arm = Arm(sys.argv[1], timeout=60).connect()
q0 = arm.stream_begin()["from_q"]
t0 = arm.status()["t"]
refused, last, n = None, None, 0
for i in range(1, 51):
    while arm.status()["t"] < t0 + i * 0.01:  # every 10 ms of the loop's time
        time.sleep(0.002)
    x = 0.15 * (1.0 - math.cos(2.0 * math.pi * 0.5 * i * 0.01))
    last = [q0[0] + x, q0[1] + 0.5 * x, q0[2] + x]
    arm.setpoint(last)
    n += 1
    if i == 20:
        try:
            arm.setpoint([q0[0] + x, 5.0, q0[2] + x])
        except ArmError as e:
            refused = [e.code, e.message]
print(json.dumps({"sent": n, "refused": refused, "last": last, "state": arm.status()["state"]}))
"""


def test_streaming_setpoints_over_vcan_stop_smoothly_on_holdover(hil):
    cfg = hil.config()
    hil.simarm(cfg, truth=False)
    hil.ndod(cfg)
    hil.ctl("enable")
    rows: list[np.ndarray] = []
    done = threading.Event()

    def record() -> None:
        for batch, _ in Arm(hil.sock, timeout=60).telemetry_batches():
            rows.append(batch)
            if done.is_set():
                return

    rec = threading.Thread(target=record, daemon=True)
    rec.start()
    p = subprocess.run(
        [sys.executable, "-c", STREAMER, str(hil.sock)], capture_output=True, text=True, timeout=WAIT
    )
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    st = hil.wait_state("HOLD", WAIT)
    done.set()
    rec.join(60)
    assert out["sent"] == 50 and out["state"] == "STREAMING", out
    assert out["refused"][0] == "refused" and "outside its limits" in out["refused"][1]
    r = np.concatenate(rows)
    state, q_ref, qd_ref, q = r[:, 2], r[:, 11], r[:, 14], r[:, 5]
    streaming = state == STREAMING
    after = np.nonzero(streaming)[0][-1]
    acc = np.abs(np.diff(qd_ref[after - 5 :])).max() / 1e-3
    drift = abs(st["hold_q"][0] - out["last"][0])
    print(f"HIL ({ACCEL}) streaming: qd_ref {qd_ref[after]:+.3f} rad/s when it stopped, peak decel"
          f" {acc:.1f} rad/s^2, rest {drift * 1e3:.1f} mrad past the last setpoint", flush=True)  # fmt: skip
    assert streaming.sum() > 400 and (state == STOPPING).any()
    assert acc <= 50.0 + 1e-6 and abs(qd_ref[-1]) < 1e-9 and abs(qd_ref[after]) > 0.1
    assert drift < abs(qd_ref[after]) * (0.1 + 0.2 / 2) + 0.02
    assert np.abs(q - q_ref)[streaming].max() < 0.02
