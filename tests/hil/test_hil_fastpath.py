"""HIL, the SocketCAN fast path (issue 15) against python-can on vcan0, frame for frame: the same frames
read by both (ids, data, flags, kernel timestamps), the same frames written by both; and ndod uses it by
default on socketcan and says so in status."""

from __future__ import annotations

import time

import can

from ndoarm.bus import Bus

from .conftest import VCAN

REPLY_IDS = {0x11, 0x12, 0x13}


def _sequence() -> list[can.Message]:
    out = []
    for i in range(60):
        out.append(can.Message(arbitration_id=0x11 + i % 3, data=bytes(range(i % 9)), is_extended_id=False))
        if i % 10 == 0:
            out.append(can.Message(arbitration_id=0x400, data=b"\x01", is_extended_id=False))  # filtered out
            out.append(can.Message(arbitration_id=0x1F0ADA00, data=b"\x02" * 8, is_extended_id=True))
            out.append(can.Message(arbitration_id=0x040, data=bytes(8), is_error_frame=True))  # bus-off
    return out


def _key(m) -> tuple:
    return (m.arbitration_id, bytes(m.data), m.is_extended_id, m.is_remote_frame, m.is_error_frame)


def _drain(b: Bus, n: int, timeout: float = 10.0) -> list:
    got: list = []
    t_end = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < t_end:
        b.wait(0.05)
        got += b.drain()
    return got


def test_the_fast_path_reads_and_writes_what_python_can_does(hil):
    fast = Bus.open("socketcan", VCAN, fast_path=True)
    slow = Bus.open("socketcan", VCAN, fast_path=False)
    tx = can.Bus(interface="socketcan", channel=VCAN)
    try:
        assert fast.path == "socketcan fast path" and slow.path == "python-can"
        for b in (fast, slow):
            b.only(REPLY_IDS)
        seq = _sequence()
        for m in seq:
            tx.send(m)
        want = [
            m for m in seq if m.is_error_frame or (not m.is_extended_id and m.arbitration_id in REPLY_IDS)
        ]
        a, b = _drain(fast, len(want)), _drain(slow, len(want))
        assert [_key(m) for m in a] == [_key(m) for m in b] == [_key(m) for m in want]
        assert all(abs(x.timestamp - y.timestamp) < 1e-6 for x, y in zip(a, b, strict=True))  # the kernel's
        for bus, frames in ((fast, a), (slow, b)):  # the error frames, as the loop classifies them
            for m in frames:
                if m.is_error_frame:
                    bus.on_error_frame(m)
        assert fast.state == slow.state == "bus-off"
        # writing: the same frames from both paths, read by a third socket
        rx = can.Bus(interface="socketcan", channel=VCAN)
        try:
            frames = [(0x1 + i % 3, bytes((i * 7 + j) % 256 for j in range(8))) for i in range(30)]
            for arb, data in frames:
                assert fast.send(arb, data) and slow.send(arb, data)
            got = []
            t_end = time.monotonic() + 10
            while len(got) < 2 * len(frames) and time.monotonic() < t_end:
                m = rx.recv(timeout=0.1)
                if m is not None:
                    got.append((m.arbitration_id, bytes(m.data), m.is_extended_id, m.dlc))
            expect = [(arb, data, False, 8) for arb, data in frames for _ in range(2)]
            assert got == expect
        finally:
            rx.shutdown()
    finally:
        for x in (fast, slow):
            x.shutdown()
        tx.shutdown()


def test_ndod_uses_the_fast_path_on_socketcan_and_says_so(hil):
    cfg = hil.config()
    hil.simarm(cfg, truth=False)
    hil.ndod(cfg)
    assert hil.status()["bus"]["path"] == "socketcan fast path"
