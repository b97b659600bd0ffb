"""The CAN bus edge: open a python-can bus from config, drain received frames without blocking, send
frames and survive a full TX queue (ENOBUFS: drop and count, never crash), purge stale frames.

Filtering: on SocketCAN the reply ids are a kernel filter. Elsewhere no software filter is installed:
python-can's software filter makes ``recv(timeout=0)`` return None after a single filtered-out frame,
which would leave the replies queued behind it; every frame is read and the codec rejects (and counts)
what is not a reply. ``drain`` reads to the end of the queue or DRAIN_LIMIT frames, and says which.
Torque is never sent with ``send_periodic`` (on SocketCAN that is the kernel's broadcast manager, which
keeps sending the last torque if the process hangs)."""

from __future__ import annotations

import contextlib
import errno
import time
from dataclasses import dataclass, field
from typing import Any

import can

from ndoarm.bus_fast import FastSocket


@dataclass(slots=True)
class BusCounters:
    sent: int = 0
    send_errors: int = 0
    tx_overflows: int = 0  # of which ENOBUFS: the interface's TX queue was full
    recv_errors: int = 0  # the socket reported an error (the link went down): nothing read that call
    received: int = 0
    error_frames: int = 0
    truncated_drains: int = 0
    error_kinds: dict[str, int] = field(default_factory=dict)


# error frames as the kernel reports them (linux/can/error.h): class bits in the id, details in data
_ERR_CLASSES = (
    (0x001, "tx-timeout"),
    (0x002, "lost-arbitration"),
    (0x004, "controller"),
    (0x008, "protocol"),
    (0x010, "transceiver"),
    (0x020, "no-ack"),
    (0x040, "bus-off"),
    (0x080, "bus-error"),
    (0x100, "restarted"),
)
_CRTL_PASSIVE, _CRTL_WARNING, _CRTL_ACTIVE = 0x30, 0x0C, 0x40  # data[1]: rx|tx passive, warning, active
# while the motors are enabled: FAULT ("link-down": the interface went down, ENETDOWN on the socket)
BUS_FAULT_STATES = ("bus-off", "error-passive", "link-down")
LINK_ERRNOS = (errno.ENETDOWN, errno.ENODEV, errno.ENXIO)


def classify_error_frame(can_id: int, data: bytes) -> tuple[str | None, tuple[str, ...]]:
    """(the controller state it reports, or None; the error classes it carries). Pure."""
    kinds = tuple(name for bit, name in _ERR_CLASSES if can_id & bit)
    state = None
    if can_id & 0x004 and len(data) > 1:
        ctrl = data[1]
        state = (
            "error-passive"
            if ctrl & _CRTL_PASSIVE
            else "error-warning"
            if ctrl & _CRTL_WARNING
            else "error-active"
            if ctrl & _CRTL_ACTIVE
            else None
        )
    if can_id & 0x100:
        state = "error-active"  # the controller restarted after bus-off (restart-ms)
    if can_id & 0x040:
        state = "bus-off"
    return state, tuple(k for k in kinds if k != "restarted") + (("restarted",) if can_id & 0x100 else ())


DRAIN_LIMIT = 4096  # frames read per drain (CHOSEN: ~0.5 s of a saturated 1 Mbit/s bus; only a flood hits it)
HOST_CLOCK_STAMPS = ("socketcan", "virtual")  # interfaces whose msg.timestamp is time.time()'s clock


class Bus:
    # seconds spent so far in a simulated arm answering inside ``send`` (sim/embedded.py); a real bus
    # has none. The loop takes it out of its own compute (daemon/pacing.py)
    arm_s: float = 0.0

    def __init__(
        self,
        bus: can.BusABC,
        reply_ids: set[int] | None = None,
        *,
        interface: str = "virtual",
        fast_path: bool = False,
    ) -> None:
        self.bus = bus
        sock = getattr(bus, "socket", None)
        self.fast = FastSocket(sock) if fast_path and interface == "socketcan" and sock is not None else None
        self.interface = interface
        self.counters = BusCounters()
        self.last_error = ""
        self.inbox: list[can.Message] = []
        self.truncated = False  # the last drain stopped at DRAIN_LIMIT with frames still queued
        self.state = "error-active"  # as the last error frame reported it
        self.host_stamps = interface in HOST_CLOCK_STAMPS
        if reply_ids:
            self.only(reply_ids)

    def only(self, ids: set[int]) -> None:
        """Receive only these ids: a kernel filter on SocketCAN; elsewhere nothing (see the module doc)."""
        if self.interface != "socketcan":
            return
        with contextlib.suppress(can.CanError, NotImplementedError):
            self.bus.set_filters([{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in sorted(ids)])

    def on_error_frame(self, msg: can.Message) -> str | None:
        """Count an error frame and follow the state it reports; returns the new state if it changed."""
        self.counters.error_frames += 1
        state, kinds = classify_error_frame(msg.arbitration_id, bytes(msg.data))
        for k in kinds:
            self.counters.error_kinds[k] = self.counters.error_kinds.get(k, 0) + 1
        if state is not None and state != self.state:
            self.state = state
            return state
        return None

    def stamp(self, msg: can.Message) -> float:
        """When a frame was received, on ``now``'s clock: the interface's timestamp where it is on that
        clock (SocketCAN's kernel time, the virtual bus), else the time it was read."""
        return msg.timestamp if self.host_stamps else time.time()

    @staticmethod
    def now() -> float:
        return time.time()

    @property
    def path(self) -> str:
        """How the loop's frames move: "socketcan fast path" (bus_fast.py) or "python-can"."""
        return "socketcan fast path" if self.fast is not None else "python-can"

    @classmethod
    def open(cls, interface: str, channel: str, bitrate: float | None = None, **kw: Any) -> Bus:
        args: dict[str, Any] = {"interface": interface, "channel": channel, "receive_own_messages": False}
        if interface not in ("virtual", "socketcan") and bitrate:
            args["bitrate"] = int(bitrate)
        return cls(can.Bus(**args), interface=interface, **kw)

    def foreign_commands(self, command_ids: set[int], seconds: float) -> int | None:
        """Listen for ``seconds`` before sending anything: the first of our command ids that someone
        else is sending on (another controller on this bus), or None. Our own frames are not echoed."""
        t_end = time.monotonic() + seconds
        while (left := t_end - time.monotonic()) > 0:
            msg = self.bus.recv(timeout=left)
            if msg is not None and not msg.is_error_frame and msg.arbitration_id in command_ids:
                return int(msg.arbitration_id)
        return None

    def _recv(self, timeout: float) -> can.Message | None:
        """One frame or None; a socket error (the link went down) is counted and becomes the bus state,
        never an exception in the loop; a frame read after it means the link is back."""
        try:
            if self.fast is not None:
                msg = self.fast.recv() if timeout <= 0.0 or self.fast.wait(timeout) else None
            else:
                msg = self.bus.recv(timeout=timeout)
        except OSError as exc:  # the fast path's socket error
            self._socket_error(can.CanOperationError(f"Error receiving: {exc.strerror}", exc.errno))
            self.counters.recv_errors += 1
            return None
        except can.CanError as exc:
            self._socket_error(exc)
            self.counters.recv_errors += 1
            return None
        if msg is not None and self.state == "link-down":
            self.state = "error-active"
        return msg

    def _socket_error(self, exc: can.CanError) -> None:
        self.last_error = str(exc)
        code = getattr(exc, "error_code", None)
        if code in LINK_ERRNOS or "Network is down" in str(exc):
            self.state = "link-down"

    def wait(self, timeout: float) -> can.Message | None:
        """Block up to ``timeout`` for one frame and keep it for the next ``drain``."""
        errors = self.counters.recv_errors
        msg = self._recv(timeout)
        if msg is not None:
            self.inbox.append(msg)
        elif self.counters.recv_errors != errors and timeout > 0.0:
            time.sleep(min(timeout, 0.001))  # a socket error returns at once: do not spin on it
        return msg

    def drain(self, limit: int = DRAIN_LIMIT) -> list[can.Message]:
        """Every frame received so far, without blocking, up to ``limit`` (then ``truncated`` is set)."""
        out = self.inbox
        self.inbox = []
        recv = self._recv
        n = len(out)
        msg = recv(0.0) if n < limit else None
        while msg is not None:
            out.append(msg)
            n += 1
            msg = recv(0.0) if n < limit else None
        self.truncated = n >= limit
        if self.truncated:
            self.counters.truncated_drains += 1
        self.counters.received += n
        return out

    def purge(self) -> int:
        """Drop every frame waiting to be read (stale replies after an e-stop)."""
        n = 0
        for _ in range(4):  # bounded: a flood must not hold the loop here
            n += len(self.drain())
            if not self.truncated:
                break
        return n

    def send(self, arbitration_id: int, data: bytes) -> bool:
        if self.fast is not None:
            try:
                self.fast.send(arbitration_id, data)
                self.counters.sent += 1
                return True
            except OSError as exc:
                return self._send_failed(
                    can.CanOperationError(f"Failed to transmit: {exc.strerror}", exc.errno)
                )
        try:
            self.bus.send(
                can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False), timeout=0.0
            )
            self.counters.sent += 1
            return True
        except can.CanError as exc:  # ENOBUFS (TX queue full), bus-off, ...: drop, count, go on
            return self._send_failed(exc)

    def _send_failed(self, exc: can.CanError) -> bool:
        self.counters.send_errors += 1
        if getattr(exc, "error_code", None) == errno.ENOBUFS or "No buffer space" in str(exc):
            self.counters.tx_overflows += 1
        self._socket_error(exc)
        self.last_error = str(exc)
        return False

    def shutdown(self) -> None:
        self.bus.shutdown()
