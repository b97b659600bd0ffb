"""Streaming setpoints over the socket: another process streams at 100 Hz (ndod paced to real time), sends
one setpoint outside the limits (refused, the motion goes on), stops mid-motion; the reference
decelerates to rest without a lunge and the daemon holds.

The streamer paces itself at 100 Hz and never ahead of the daemon's clock (its status ``t``): on a loaded
machine ndod runs slower than real time, and a stream paced by the wall clock alone then covered too few
cycles (236 streaming rows of the 400 checked, seen here at load 9); paced by the status alone (at most
20 ms old) its setpoints came in bursts, and the reference had stopped before the holdover. What stays
wall-clock is the holdover's contract between two processes: a streamer descheduled for more than
holdover_s (0.1 s) while ndod runs on ends the stream early, as it should. It cannot be an event (ndod's
time does not wait for a client); the same behaviour is tested deterministically, in cycles, in
test_streaming.py."""

from __future__ import annotations

from ndoarm.client import Arm

from .support import Ndod, Recorder, check_stopped_stream, run_streamer

STREAMER = r"""
import json, math, sys, time
from ndoarm.client import Arm, ArmError
arm = Arm(sys.argv[1]).connect()
clock = Arm(sys.argv[1]).connect()  # the daemon's time, on a connection of its own (paced at 200 /s)
q0 = arm.stream_begin()["from_q"]
t0, i, refused, last = clock.status()["t"], 0, None, None
w0 = time.monotonic()
while True:
    i += 1
    t = i / 100.0
    if t > 0.5:
        break  # stop mid-motion: the cosine is at its fastest
    time.sleep(max(0.0, w0 + t - time.monotonic()))  # 100 Hz, and never ahead of the daemon's time:
    while clock.status()["t"] < t0 + t - 0.02:  # a status is <= 20 ms old
        time.sleep(0.006)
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
