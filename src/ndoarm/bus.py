"""The CAN bus edge: open a python-can bus from config, drain received frames without blocking, send
frames and survive a full TX queue (ENOBUFS: drop and count, never crash), purge stale frames.
Torque is never sent with ``send_periodic`` (on SocketCAN that is the kernel's broadcast manager, which
keeps sending the last torque if the process hangs)."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Any

import can


@dataclass(slots=True)
class BusCounters:
    sent: int = 0
    send_errors: int = 0
    received: int = 0
    error_frames: int = 0


class Bus:
    def __init__(self, bus: can.BusABC, reply_ids: set[int] | None = None) -> None:
        self.bus = bus
        self.counters = BusCounters()
        self.last_error = ""
        self.inbox: list[can.Message] = []
        if reply_ids:
            self.only(reply_ids)

    def only(self, ids: set[int]) -> None:
        """Receive only these ids (a kernel-side filter on SocketCAN, software filtering elsewhere)."""
        with contextlib.suppress(can.CanError, NotImplementedError):
            self.bus.set_filters([{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in sorted(ids)])

    @classmethod
    def open(cls, interface: str, channel: str, bitrate: float | None = None, **kw: Any) -> Bus:
        args: dict[str, Any] = {"interface": interface, "channel": channel, "receive_own_messages": False}
        if interface not in ("virtual", "socketcan") and bitrate:
            args["bitrate"] = int(bitrate)
        return cls(can.Bus(**args), **kw)

    def foreign_commands(self, command_ids: set[int], seconds: float) -> int | None:
        """Listen for ``seconds`` before sending anything: the first of our command ids that someone
        else is sending on (another controller on this bus), or None. Our own frames are not echoed."""
        import time

        t_end = time.monotonic() + seconds
        while (left := t_end - time.monotonic()) > 0:
            msg = self.bus.recv(timeout=left)
            if msg is not None and not msg.is_error_frame and msg.arbitration_id in command_ids:
                return int(msg.arbitration_id)
        return None

    def wait(self, timeout: float) -> can.Message | None:
        """Block up to ``timeout`` for one frame and keep it for the next ``drain``."""
        msg = self.bus.recv(timeout=timeout)
        if msg is not None:
            self.inbox.append(msg)
        return msg

    def drain(self) -> list[can.Message]:
        """Every frame received so far, without blocking."""
        out = self.inbox
        self.inbox = []
        recv = self.bus.recv
        msg = recv(timeout=0.0)
        while msg is not None:
            out.append(msg)
            msg = recv(timeout=0.0)
        self.counters.received += len(out)
        return out

    def purge(self) -> int:
        """Drop every frame waiting to be read (stale replies after an e-stop)."""
        return len(self.drain())

    def send(self, arbitration_id: int, data: bytes) -> bool:
        try:
            self.bus.send(
                can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False), timeout=0.0
            )
            self.counters.sent += 1
            return True
        except can.CanError as exc:  # ENOBUFS (TX queue full), bus-off, ...: drop, count, go on
            self.counters.send_errors += 1
            self.last_error = str(exc)
            return False

    def shutdown(self) -> None:
        self.bus.shutdown()
