"""Bus health (issue 13): error frames classified as the kernel reports them (linux/can/error.h), the bus
state shown, and error-passive or bus-off while the motors are enabled -> FAULT with that reason."""

from __future__ import annotations

import threading

import can
import pytest

from ndoarm.bus import BUS_FAULT_STATES, classify_error_frame
from ndoarm.daemon import RequestError
from ndoarm.daemon.safety import State
from ndoarm.sim.config import SimConfig

from .support import Rig

CAN_ERR_CRTL, CAN_ERR_ACK, CAN_ERR_BUSOFF, CAN_ERR_RESTARTED = 0x4, 0x20, 0x40, 0x100


def _err(can_id: int, data1: int = 0) -> can.Message:
    return can.Message(arbitration_id=can_id, data=bytes([0, data1, 0, 0, 0, 0, 0, 0]), is_error_frame=True)


def test_error_frames_are_classified():
    assert classify_error_frame(CAN_ERR_BUSOFF, bytes(8)) == ("bus-off", ("bus-off",))
    assert classify_error_frame(CAN_ERR_CRTL, bytes([0, 0x20, 0, 0, 0, 0, 0, 0])) == (
        "error-passive",
        ("controller",),
    )
    assert classify_error_frame(CAN_ERR_CRTL, bytes([0, 0x08, 0, 0, 0, 0, 0, 0]))[0] == "error-warning"
    assert classify_error_frame(CAN_ERR_ACK, bytes(8)) == (None, ("no-ack",))
    assert classify_error_frame(CAN_ERR_RESTARTED, bytes(8))[0] == "error-active"
    assert set(BUS_FAULT_STATES) == {"bus-off", "error-passive", "link-down"}


@pytest.mark.parametrize(
    ("can_id", "data1", "state"), [(CAN_ERR_BUSOFF, 0, "bus-off"), (CAN_ERR_CRTL, 0x20, "error-passive")]
)
def test_bus_off_or_error_passive_while_enabled_faults_and_recovers_after_a_restart(can_id, data1, state):
    r = Rig(SimConfig(pace="lockstep", q0=(0.0, 0.0, 0.0))).start()
    try:
        d = r.daemon
        d.enable()
        r.wait_sim_time(d.t + 0.1)
        r.sim_bus.send(_err(can_id, data1))
        r.wait(lambda d: d.state == State.FAULT, "fault", timeout=30)
        assert d.fault_reason.startswith(f"bus_error: the bus went {state}")
        assert d.status()["bus"]["state"] == state
        d.reset()
        with pytest.raises(RequestError, match=f"the bus is {state}"):
            d.enable()
        r.sim_bus.send(_err(CAN_ERR_RESTARTED))  # the controller restarted (restart-ms): error-active
        r.wait(lambda d: d.status()["bus"]["state"] == "error-active", "restart")
        d.enable()
        assert d.state == State.HOLD
        assert d.stats_summary()["bus"]["error_kinds"][state if state == "bus-off" else "controller"] >= 1
    finally:
        r.close()


def test_a_link_down_while_enabled_faults_and_reset_works_once_it_is_back(monkeypatch):
    r = Rig(SimConfig(pace="lockstep", q0=(0.0, 0.0, 0.0))).start()
    try:
        d = r.daemon
        d.enable()
        r.wait_sim_time(d.t + 0.1)
        real = r.bus.bus.recv
        down = threading.Event()
        down.set()

        def recv(timeout=None):
            if down.is_set():
                raise can.CanOperationError("Error receiving: Network is down [Error Code 100]", 100)
            return real(timeout=timeout)

        monkeypatch.setattr(r.bus.bus, "recv", recv)
        r.wait(lambda d: d.state == State.FAULT, "fault", timeout=30)
        assert d.fault_reason.startswith("bus_error: the bus went link-down"), d.fault_reason
        assert r.loop.is_alive() and d.stats_summary()["bus"]["recv_errors"] > 0
        down.clear()
        r.wait(lambda d: d.status()["bus"]["state"] == "error-active", "the link back")
        d.reset()
        d.enable()
        assert d.state == State.HOLD
    finally:
        r.close()
