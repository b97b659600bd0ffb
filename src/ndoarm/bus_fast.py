"""The loop's own frames straight on python-can's SocketCAN socket (issue 15): python-can opens and
configures the socket (kernel filters, error mask, SO_TIMESTAMPNS) and serves everything else; the loop
reads its replies with ``recvmsg_into`` into a preallocated buffer (the kernel's receive timestamp kept:
freshness depends on it) and writes its commands with ``send`` of packed bytes, both non-blocking.
bench/bench_socketcan.py measures both paths; the HIL suite cross-checks them frame for frame.

The pure parts (``pack_frame``, ``parse_frame``) are checked against python-can's own codec in
tests/test_bus_fast.py."""

from __future__ import annotations

import select
import socket
import struct
from typing import NamedTuple

CAN_EFF_FLAG, CAN_RTR_FLAG, CAN_ERR_FLAG = 0x80000000, 0x40000000, 0x20000000
CAN_MTU = 16
# struct can_frame: can_id (with flags), len, __pad, __res0, len8_dlc (= len, as python-can writes it), data
FRAME = struct.Struct("=IB2xB8s")
HEAD = struct.Struct("=IB")
TIMESPEC = struct.Struct("@ll")
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)
ANC_SIZE = socket.CMSG_SPACE(TIMESPEC.size)
_DONTWAIT = socket.MSG_DONTWAIT


class Frame(NamedTuple):
    """What the loop reads of a frame (the attributes of can.Message it uses)."""

    arbitration_id: int
    data: bytes
    timestamp: float
    is_extended_id: bool
    is_remote_frame: bool
    is_error_frame: bool


def pack_frame(arbitration_id: int, data: bytes, extended: bool = False) -> bytes:
    """A classic CAN frame's 16 bytes (data up to 8 bytes)."""
    can_id = (arbitration_id & 0x1FFFFFFF) | CAN_EFF_FLAG if extended else arbitration_id & 0x7FF
    return FRAME.pack(can_id, len(data), len(data), bytes(data))


def parse_frame(buf: bytes | bytearray | memoryview, n: int, timestamp: float) -> Frame:
    """The frame in the first n bytes of buf, as python-can would report it."""
    can_id, length = HEAD.unpack_from(buf)
    ext = bool(can_id & CAN_EFF_FLAG)
    return Frame(
        can_id & 0x1FFFFFFF if ext else can_id & 0x7FF,
        bytes(buf[8 : 8 + min(length, 8)]),
        timestamp,
        ext,
        bool(can_id & CAN_RTR_FLAG),
        bool(can_id & CAN_ERR_FLAG),
    )


def _stamp(anc: list[tuple[int, int, bytes]]) -> float:
    if anc and anc[0][1] == SO_TIMESTAMPNS:  # the one control message python-can's socket asks for
        s, ns = TIMESPEC.unpack_from(anc[0][2])
        return s + ns * 1e-9
    return -1.0  # no kernel timestamp: never fresh (the loop's freshness check fails safe)


class FastSocket:
    """Non-blocking reads and writes of classic CAN frames on an already configured SocketCAN socket."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.buf = bytearray(CAN_MTU * 5)  # a CAN FD frame (72 bytes) fits: it is read and dropped
        self.view = memoryview(self.buf)
        self.out = bytearray(CAN_MTU)
        self._poll = select.poll()
        self._poll.register(sock.fileno(), select.POLLIN)

    def recv(self) -> Frame | None:
        """One waiting frame, or None (EAGAIN); OSError for a socket error (the link went down)."""
        try:
            n, anc, _, _ = self.sock.recvmsg_into([self.view], ANC_SIZE, _DONTWAIT)
        except BlockingIOError:
            return None
        if n != CAN_MTU:  # CAN FD or a short read: not a frame of ours
            return self.recv()
        return parse_frame(self.buf, n, _stamp(anc))

    def wait(self, timeout: float) -> bool:
        """True once a frame is waiting (at most ``timeout`` s)."""
        return bool(self._poll.poll(max(0.0, timeout) * 1e3))

    def send(self, arbitration_id: int, data: bytes) -> None:
        """OSError (ENOBUFS: the TX queue is full; ENETDOWN) for the caller to count."""
        FRAME.pack_into(self.out, 0, arbitration_id & 0x7FF, len(data), len(data), data)
        self.sock.send(self.out, _DONTWAIT)
