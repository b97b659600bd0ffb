"""Cost of the simulated arm per 1 ms period (issue 25 item 2), on the platform config:
- the plant alone: ``SimPlant.advance(tau, 1 ms)`` at each plant rate, the arm moving (torques that track
  a sine with a PD) and holding still (gravity held, inside the friction);
- the embedded arm's whole work per cycle, as ndod's EmbeddedBus does it: three torque frames, each
  followed by ``SimArm.pump`` (decode, motor model, reply, and on the third the plant's period).
Medians and p99 of the wall time, and the median of the thread's CPU time (which a shared machine's
load inflates far less), microseconds per period; figures, not pass/fail. Runs against any tree
(PYTHONPATH): the API it uses is the same before and after. Usage: bench_plant.py [PERIODS [RATE_HZ...]]
(rates: 10 kHz, the sim's default and any given)."""

from __future__ import annotations

import gc
import itertools
import math
import statistics
import sys
import time

import can

from ndoarm.config import load_yaml
from ndoarm.control.model import consts, terms
from ndoarm.control.params import parse_arm
from ndoarm.motor import parse_joints
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.sim.config import SimConfig
from ndoarm.sim.plant import SimPlant
from ndoarm.sim.server import SimArm

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
PLATFORM = ROOT / "configs" / "platform.yaml"
_chan = itertools.count()


def controller(arm, moving: bool):
    k = consts(arm.scaled(0.98))

    def tau(t: float, q, qd):
        g = terms(k, q[1], q[2])
        if not moving:
            return (0.0, g.G2, g.G3)
        kp, kd = (20.0, 20.0, 8.0), (0.6, 0.6, 0.15)
        return tuple(
            (0.0, g.G2, g.G3)[i] + kp[i] * (math.sin(t) - q[i]) + kd[i] * (math.cos(t) - qd[i])
            for i in range(3)
        )

    return tau


def bench_plant(arm, rate: float, moving: bool, n: int) -> list[tuple[float, float]]:
    p = SimPlant(arm, (0.0, 0.3, 0.3), (), rate)
    law = controller(arm, moving)
    out = []
    for i in range(n):
        tau = law(i * 1e-3, p.q, p.qd)
        t0, c0 = time.perf_counter(), time.thread_time()
        p.advance(tau, 1e-3)
        out.append((time.perf_counter() - t0, time.thread_time() - c0))
    return out


def bench_embedded(arm, joints, rate: float, moving: bool, n: int) -> list[tuple[float, float]]:
    chan = f"benchplant{next(_chan)}"
    host = can.Bus(interface="virtual", channel=chan, receive_own_messages=False)
    sim_bus = can.Bus(interface="virtual", channel=chan, receive_own_messages=False)
    codec = codec_for_config(PLATFORM, joints)
    sim = SimArm(
        arm, joints, codec, SimConfig(pace="lockstep", plant_rate_hz=rate, q0=(0.0, 0.3, 0.3)), sim_bus
    )
    law = controller(arm, moving)
    q, qd = [0.0, 0.3, 0.3], [0.0, 0.0, 0.0]
    for i in range(3):
        arb, data = codec.special(i, "enter")
        host.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
        sim.pump(0.0)
    while host.recv(timeout=0.0) is not None:
        pass
    out = []
    try:
        for k in range(n):
            tau = law(k * 1e-3, q, qd)
            spent = cpu = 0.0
            for i in range(3):
                arb, data = codec.encode_torque(i, tau[i])
                host.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
                t0, c0 = time.perf_counter(), time.thread_time()
                sim.pump(0.0)  # what EmbeddedBus.send does after each frame
                spent += time.perf_counter() - t0
                cpu += time.thread_time() - c0
            out.append((spent, cpu))
            msg = host.recv(timeout=0.0)
            while msg is not None:
                r = codec.decode(msg.arbitration_id, bytes(msg.data))
                if hasattr(r, "position"):
                    q[r.joint], qd[r.joint] = r.position, r.velocity
                msg = host.recv(timeout=0.0)
    finally:
        host.shutdown()
        sim_bus.shutdown()
    return out


def fmt(xs: list[tuple[float, float]]) -> str:
    us = sorted(x[0] * 1e6 for x in xs)
    cpu = statistics.median(x[1] * 1e6 for x in xs)
    p99 = us[int(0.99 * (len(us) - 1))]
    return f"wall median {statistics.median(us):7.1f} us   p99 {p99:7.1f} us   cpu median {cpu:7.1f} us"


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 3000
    d = load_yaml(PLATFORM)
    arm = parse_arm(d["arm"])
    joints = parse_joints(d["joints"])
    default = SimConfig().plant_rate_hz
    rates = sorted({10_000.0, default, *(float(x) for x in sys.argv[2:])}, reverse=True)
    print(f"simulated arm per 1 ms period, platform config, {n} periods per row (sim default {default:g} Hz)")
    gc.disable()
    try:
        for rate in rates:
            for moving in (True, False):
                what = "moving (PD on sin t)" if moving else "holding (gravity only)"
                xs = bench_plant(arm, rate, moving, n)
                print(f"plant alone     {rate / 1e3:4g} kHz  {what:<24} {fmt(xs)}")
        for rate in rates:
            for moving in (True, False):
                what = "moving (PD on sin t)" if moving else "holding (gravity only)"
                xs = bench_embedded(arm, joints, rate, moving, n)
                print(f"embedded arm    {rate / 1e3:4g} kHz  {what:<24} {fmt(xs)}")
    finally:
        gc.enable()
    return 0


if __name__ == "__main__":
    sys.exit(main())
