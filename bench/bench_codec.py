"""Cost of one control cycle's codec work: 3 torque commands encoded and 3 replies decoded, with the
DBC-derived fast path (the loop's) and with cantools itself, plus the python-can Message objects the bus
layer builds. Prints median and p99 in microseconds. Target (issue 3): <= 10 us median (fast path)."""

from __future__ import annotations

import gc
import statistics
import sys
import time
from pathlib import Path

import can
import yaml

from ndoarm.motor import Codec, parse_joints

ROOT = Path(__file__).resolve().parents[1]
N = 20000


def replies(codec: Codec) -> list[tuple[int, bytes]]:
    out = []
    for j in codec.joints:
        # a plausible reply: mid-range position, ~0 velocity and torque; motor id / status in byte 0
        first = (0x10 | j.can_id) if j.motor.reply == "damiao8" else j.can_id
        body = bytes([first, 0x80, 0x10, 0x7F, 0xF8, 0x00])
        out.append((j.reply_id, body + (b"\x1e\x00" if j.motor.reply != "katz6" else b"")))
    return out


def bench(codec: Codec, with_messages: bool) -> tuple[float, float]:
    frames = replies(codec)
    taus = [(0.01 * (i % 100), -0.02 * (i % 50), 0.03) for i in range(N)]
    clock = time.perf_counter_ns
    samples = [0] * N
    gc.collect()
    gc.disable()
    try:
        for k in range(N):
            tau = taus[k]
            t0 = clock()
            for i in range(3):
                arb, data = codec.encode_torque(i, tau[i])
                if with_messages:
                    can.Message(arbitration_id=arb, data=data, is_extended_id=False)
            for arb, data in frames:
                codec.decode(arb, data)
            samples[k] = clock() - t0
    finally:
        gc.enable()
    samples.sort()
    return statistics.median(samples) / 1e3, samples[int(0.99 * N)] / 1e3


def main() -> int:
    cfg = sys.argv[1] if len(sys.argv) > 1 else "platform"
    joints = parse_joints(yaml.safe_load((ROOT / "configs" / f"{cfg}.yaml").read_text())["joints"])
    print(f"codec work per cycle (3 encodes + 3 decodes), {N} cycles, config {cfg}")
    print(f"{'path':<34} {'median us':>10} {'p99 us':>10}")
    for fast in (True, False):
        for msgs in (False, True):
            codec = Codec.from_files(ROOT / "dbc" / f"{cfg}.dbc", joints, fast=fast)
            med, p99 = bench(codec, msgs)
            name = ("DBC-derived fast path" if fast else "cantools encode/decode") + (
                " + can.Message" if msgs else ""
            )
            print(f"{name:<34} {med:>10.2f} {p99:>10.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
