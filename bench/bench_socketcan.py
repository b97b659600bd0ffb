"""The cycle's frames over a real SocketCAN bus (issue 15): python-can's socketcan send and recv per frame
(with the kernel filters ndod sets) against a raw AF_CAN socket with preallocated buffers (send of packed
bytes; recv_into + struct.unpack_from) and against ndod's fast path (bus_fast.py: recvmsg_into with the
kernel timestamp, send of packed bytes, both on python-can's own socket); then the whole cycle (drain 3
replies, control, limit, encode, send 3) over the socket with either path, as a ratio to the same cycle
on python-can's virtual bus, in one run.

Needs vcan0: natively, or in the qemu guest (`make bench-hil`). Emulated (TCG) guests slow everything:
compare the ratios, never the absolute times.

    python bench/bench_socketcan.py [N_FRAMES] [N_CYCLES]
"""

from __future__ import annotations

import socket
import statistics
import struct
import sys
import time
from dataclasses import replace
from pathlib import Path

import can

from ndoarm.bus import Bus
from ndoarm.bus_fast import FRAME, FastSocket, pack_frame
from ndoarm.daemon import Daemon, load_config
from ndoarm.daemon.requests import Request
from ndoarm.logs import setup as setup_logs
from ndoarm.motor.dbcgen import codec_for_config

CHAN = "vcan0"
REPLY_IDS = (0x11, 0x12, 0x13)
ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "vcan.yaml"
BATCH = 100  # frames queued at a time (well inside the socket's receive buffer)


def _filters() -> list[dict]:
    return [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in REPLY_IDS]


def _raw_socket() -> socket.socket:
    s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
    s.bind((CHAN,))
    return s


def _med_us(xs: list[int]) -> float:
    return statistics.median(xs) / 1e3


def per_frame(n: int) -> dict[str, float]:
    tx = can.Bus(interface="socketcan", channel=CHAN)
    rx = can.Bus(interface="socketcan", channel=CHAN)
    rx.set_filters(_filters())
    raw_tx = _raw_socket()
    raw_rx = _raw_socket()
    filt = b"".join(struct.pack("=II", i, 0x7FF) for i in REPLY_IDS)
    raw_rx.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, filt)
    raw_rx.setblocking(False)
    fast_rx = FastSocket(rx.socket)
    fast_tx = FastSocket(tx.socket)
    msg = can.Message(arbitration_id=0x11, data=bytes(range(8)), is_extended_id=False)
    packed = pack_frame(0x11, bytes(range(8)))
    buf = bytearray(16)
    out: dict[str, list[int]] = {
        k: [] for k in ("pc_send", "raw_send", "fast_send", "pc_recv", "raw_recv", "fast_recv")
    }
    pc = time.perf_counter_ns

    def drain_all() -> None:
        while rx.recv(timeout=0.0) is not None:
            pass
        while True:
            try:
                raw_rx.recv_into(buf)
            except BlockingIOError:
                break

    done = 0
    while done < n:
        k = min(BATCH, n - done)
        # sends (each receiver gets a copy; drained untimed below)
        for _ in range(k):
            t0 = pc()
            tx.send(msg)
            out["pc_send"].append(pc() - t0)
        drain_all()
        for _ in range(k):
            t0 = pc()
            raw_tx.send(packed)
            out["raw_send"].append(pc() - t0)
        drain_all()
        for _ in range(k):
            t0 = pc()
            fast_tx.send(0x11, bytes(range(8)))
            out["fast_send"].append(pc() - t0)
        drain_all()
        # receives: k frames queued, then read one by one
        for _ in range(k):
            raw_tx.send(packed)
        time.sleep(0.002)
        for _ in range(k):
            t0 = pc()
            m = rx.recv(timeout=0.0)
            out["pc_recv"].append(pc() - t0)
            assert m is not None
        t_wait = time.monotonic() + 0.5
        got = 0
        while got < k and time.monotonic() < t_wait:  # the raw receiver's copies of the same frames
            t0 = pc()
            try:
                raw_rx.recv_into(buf)
                FRAME.unpack_from(buf)
            except BlockingIOError:
                continue
            out["raw_recv"].append(pc() - t0)
            got += 1
        for _ in range(k):
            raw_tx.send(packed)
        time.sleep(0.002)
        for _ in range(k):
            t0 = pc()
            f = fast_rx.recv()
            out["fast_recv"].append(pc() - t0)
            assert f is not None and f.timestamp > 0
        drain_all()
        done += k
    for b in (tx, rx):
        b.shutdown()
    raw_tx.close()
    raw_rx.close()
    return {k: _med_us(v) for k, v in out.items()}


def _enabled(cfg, i: int) -> int:
    """The status field of an enabled motor that reports no fault (Damiao: 1, others: 0)."""
    return 1 if cfg.joints[i].motor.reply == "damiao8" else 0


def cycle(n: int, path: str) -> float:
    """Median us of Daemon.cycle in HOLD, its 3 replies sent just before each (from another socket)."""
    cfg = load_config(CONFIG)
    cfg = replace(cfg, safety=replace(cfg.safety, max_missed_replies=100, max_reply_age_s=10.0))
    codec = codec_for_config(CONFIG, cfg.joints)
    chan = CHAN if path != "virtual" else "bench-socketcan"
    iface = "virtual" if path == "virtual" else "socketcan"
    peer = can.Bus(interface=iface, channel=chan)
    bus = Bus.open(iface, chan, fast_path=path == "fast")
    bus.only(set(REPLY_IDS))
    d = Daemon(cfg, bus, codec, setup_logs("error", json=True), pacing="replies")
    q = (0.0, -1.5707963, 0.0)
    replies = [
        can.Message(arbitration_id=a, data=codec_reply, is_extended_id=False)
        for a, codec_reply in (
            codec.motor.encode_reply(i, q[i], 0.0, 0.0, 30.0, _enabled(cfg, i)) for i in range(3)
        )
    ]
    times = []
    for k in range(n + 50):
        for m in replies:
            peer.send(m)
        deadline = time.monotonic() + 0.5
        while len(bus.inbox) < 3 and time.monotonic() < deadline:  # the replies on their way (untimed)
            bus.wait(0.01)
        if k == 20:
            d.requests.put(Request("enable", {}))
        d.k = k
        t0 = time.perf_counter_ns()
        d.cycle(time.monotonic())
        dt = time.perf_counter_ns() - t0
        while peer.recv(timeout=0.0) is not None:  # the daemon's commands, read away (untimed)
            pass
        if k >= 50:
            times.append(dt)
    assert d.state.name == "HOLD", (path, d.state, d.fault_reason)
    bus.shutdown()
    peer.shutdown()
    return _med_us(times)


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 3000
    nc = int(sys.argv[2]) if len(sys.argv) > 2 else 1000
    if not Path(f"/sys/class/net/{CHAN}").exists():
        print(f"no {CHAN} here: run `make bench-hil` (a qemu guest) or create vcan0")
        return 2
    f = per_frame(n)
    print(f"per frame on {CHAN}, median of {n} (us):")
    for op in ("send", "recv"):
        pcx, raw, fast = f[f"pc_{op}"], f[f"raw_{op}"], f[f"fast_{op}"]
        print(
            f"  {op}: python-can {pcx:8.1f}   raw {raw:8.1f}   fast path {fast:8.1f}"
            f"   python-can / raw {pcx / raw:5.1f}x   python-can / fast path {pcx / fast:5.1f}x"
        )
    c = {p: cycle(nc, p) for p in ("virtual", "python-can", "fast")}
    print(f"whole cycle (drain 3, control, limit, encode, send 3), median of {nc} (us):")
    print(
        f"  virtual bus {c['virtual']:8.1f}   socketcan via python-can {c['python-can']:8.1f}"
        f" ({c['python-can'] / c['virtual']:.2f}x)   socketcan fast path {c['fast']:8.1f}"
        f" ({c['fast'] / c['virtual']:.2f}x)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
