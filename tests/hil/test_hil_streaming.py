"""HIL, streaming setpoints over vcan (issue 14): a client process streams a motion paced by the daemon's
own clock (10 ms of loop time apart, so an emulated guest's speed changes nothing measured), sends one
setpoint outside the limits (refused, the motion goes on), then stops mid-motion: the reference
decelerates to rest within streaming.max_accel and the daemon holds, near the last setpoint."""

from __future__ import annotations

from ..support import Recorder, check_stopped_stream, run_streamer
from .conftest import ACCEL, SLOW

WAIT = 1800.0 if SLOW else 120.0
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
    assert hil.status()["bus"]["path"] == "socketcan fast path"  # ndod's default on socketcan
    hil.ctl("enable")
    rec = Recorder(hil.sock, timeout=60)
    out = run_streamer(STREAMER, hil.sock, WAIT)
    st = hil.wait_state("HOLD", WAIT)
    v, acc, drift = check_stopped_stream(rec.stop(), out, st["hold_q"])
    print(f"HIL ({ACCEL}) streaming: qd_ref {v:+.3f} rad/s when it stopped, peak decel {acc:.1f} rad/s^2,"
          f" rest {drift * 1e3:.1f} mrad past the last setpoint", flush=True)  # fmt: skip
