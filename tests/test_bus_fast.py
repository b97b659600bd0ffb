"""The SocketCAN fast path's pure parts against python-can's own frame codec, and its socket handling
on a datagram socketpair (the HIL suite runs it on vcan0: tests/hil/test_hil_fastpath.py)."""

from __future__ import annotations

import socket

import can
import pytest
from can.interfaces.socketcan.socketcan import build_can_frame

from ndoarm.bus import Bus
from ndoarm.bus_fast import CAN_ERR_FLAG, CAN_RTR_FLAG, FastSocket, pack_frame, parse_frame

CASES = [
    can.Message(arbitration_id=0x11, data=bytes(range(8)), is_extended_id=False),
    can.Message(arbitration_id=0x7FF, data=b"\x01\x02\x03", is_extended_id=False),
    can.Message(arbitration_id=0x1F0ADA00, data=b"\xaa" * 8, is_extended_id=True),
    can.Message(arbitration_id=0x12, data=b"", is_extended_id=False),
]


@pytest.mark.parametrize("msg", CASES, ids=lambda m: f"{m.arbitration_id:#x}/{m.dlc}")
def test_pack_and_parse_agree_with_python_can(msg):
    raw = build_can_frame(msg)
    assert pack_frame(msg.arbitration_id, bytes(msg.data), msg.is_extended_id) == raw[:16]
    f = parse_frame(raw, 16, 12.5)
    assert (f.arbitration_id, f.data, f.is_extended_id, f.is_remote_frame, f.is_error_frame) == (
        msg.arbitration_id,
        bytes(msg.data),
        msg.is_extended_id,
        False,
        False,
    )
    assert f.timestamp == 12.5


def test_error_and_remote_flags_are_read():
    err = parse_frame(
        pack_frame(0, bytes(8))[:0] + (0x040 | CAN_ERR_FLAG).to_bytes(4, "little") + bytes(12), 16, 0
    )
    assert err.is_error_frame and err.arbitration_id == 0x040
    rtr = parse_frame((0x123 | CAN_RTR_FLAG).to_bytes(4, "little") + bytes(12), 16, 0)
    assert rtr.is_remote_frame and rtr.arbitration_id == 0x123


def test_the_fast_socket_reads_without_blocking_and_a_frame_without_a_kernel_stamp_is_never_fresh():
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        fs = FastSocket(b)
        assert fs.recv() is None and not fs.wait(0.0)
        a.send(pack_frame(0x11, b"\x01\x02"))
        a.send(b"\x00" * 72)  # a CAN FD frame: skipped
        a.send(pack_frame(0x12, b"\x03"))
        assert fs.wait(0.1)
        f1, f2 = fs.recv(), fs.recv()
        assert (f1.arbitration_id, f1.data, f2.arbitration_id, f2.data) == (0x11, b"\x01\x02", 0x12, b"\x03")
        assert f1.timestamp < 0  # no SO_TIMESTAMPNS here: older than any command, never fresh
        assert fs.recv() is None
        fs.send(0x3, bytes(range(8)))
        assert a.recv(64) == pack_frame(0x3, bytes(range(8)))
    finally:
        a.close()
        b.close()


def test_the_bus_uses_the_fast_path_only_on_socketcan():
    v = can.Bus(interface="virtual", channel="fastpath-test")
    try:
        b = Bus(v, interface="virtual", fast_path=True)
        assert b.fast is None and b.path == "python-can"
    finally:
        v.shutdown()
