"""The bus edge: another-controller probe, send errors counted not raised, draining."""

from __future__ import annotations

import threading

import can

from ndoarm.bus import BUS_FAULT_STATES, Bus


def test_another_controller_is_detected_before_we_send():
    other = can.Bus(interface="virtual", channel="bustest-a")
    ours = Bus.open("virtual", "bustest-a")
    stop = threading.Event()

    def chatter() -> None:
        while not stop.is_set():
            other.send(can.Message(arbitration_id=0x2, data=bytes(8), is_extended_id=False))
            stop.wait(0.01)

    t = threading.Thread(target=chatter)
    t.start()
    try:
        assert ours.foreign_commands({1, 2, 3}, 0.3) == 2
    finally:
        stop.set()
        t.join()
    ours.drain()
    assert ours.foreign_commands({1, 2, 3}, 0.1) is None
    other.shutdown()
    ours.shutdown()


class _FullQueue(can.BusABC):
    def __init__(self) -> None:
        super().__init__(channel="x")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError("Failed to transmit: No buffer space available [Error Code 105]")

    def _recv_internal(self, timeout: float | None):
        return None, False


def test_a_full_tx_queue_is_counted_not_raised():
    b = Bus(_FullQueue())
    assert b.send(0x1, bytes(8)) is False and b.send(0x1, bytes(8)) is False
    assert b.counters.send_errors == 2 and "No buffer space" in b.last_error
    assert b.drain() == []


def test_drain_keeps_frames_seen_while_waiting():
    tx = can.Bus(interface="virtual", channel="bustest-b")
    rx = Bus.open("virtual", "bustest-b")
    for i in range(3):
        tx.send(can.Message(arbitration_id=0x10 + i, data=b"\x01", is_extended_id=False))
    assert rx.wait(1.0) is not None
    assert [m.arbitration_id for m in rx.drain()] == [0x10, 0x11, 0x12]
    assert rx.counters.received == 3
    tx.shutdown()
    rx.shutdown()


class _LinkDown(can.BusABC):
    """A SocketCAN socket whose interface went down: recv and send raise ENETDOWN until it is back."""

    def __init__(self) -> None:
        super().__init__(channel="x")
        self.down = True
        self.queue: list[can.Message] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.down:
            raise can.CanOperationError("Failed to transmit: Network is down [Error Code 100]", 100)

    def _recv_internal(self, timeout: float | None):
        if self.down:
            raise can.CanOperationError("Error receiving: Network is down [Error Code 100]", 100)
        return (self.queue.pop(0) if self.queue else None), False


def test_a_link_that_goes_down_is_a_bus_state_not_a_crash_and_comes_back():
    raw = _LinkDown()
    b = Bus(raw)
    assert b.drain() == [] and b.wait(0.0) is None  # no exception reaches the loop
    assert b.send(0x1, bytes(8)) is False
    assert b.state == "link-down" and b.counters.recv_errors == 2 and b.counters.send_errors == 1
    assert "link-down" in BUS_FAULT_STATES
    raw.down = False
    raw.queue.append(can.Message(arbitration_id=0x11, data=bytes(8), is_extended_id=False))
    assert len(b.drain()) == 1 and b.state == "error-active"  # a frame read: the link is back
