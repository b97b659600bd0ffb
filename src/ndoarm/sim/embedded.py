"""The simulated arm inside ndod's process (configs/sim.yaml): the daemon's bus hands each frame to the
arm as it sends it, and the arm answers at once, as hardware does. No thread: nothing competes with the
loop for the GIL, so clock pacing works as well as replies pacing (a simulated arm in a thread of its own
missed replies whenever the loop held the GIL through its spin tail). The time the arm takes inside
``send`` is counted in ``arm_s``: the loop reports it apart from its own compute."""

from __future__ import annotations

import time
from typing import Any

import can

from ndoarm.bus import Bus
from ndoarm.sim.server import SimArm


class EmbeddedBus(Bus):
    """A Bus on python-can's virtual interface whose ``send`` lets the simulated arm answer."""

    def __init__(self, channel: str, make_arm: Any) -> None:
        self.arm_bus = can.Bus(interface="virtual", channel=channel)
        self.arm: SimArm = make_arm(self.arm_bus)
        super().__init__(can.Bus(interface="virtual", channel=channel, receive_own_messages=False))

    def send(self, arbitration_id: int, data: bytes) -> bool:
        ok = super().send(arbitration_id, data)
        t0 = time.perf_counter()
        self.arm.pump(0.0)
        self.arm_s += time.perf_counter() - t0  # the arm's work, not ndod's (daemon/pacing.py)
        return ok

    def shutdown(self) -> None:
        super().shutdown()
        self.arm_bus.shutdown()
