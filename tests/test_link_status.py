"""The service process's status snapshot (daemon/link.py ServiceLink): a status read after a request
sees its effect, also when another client's status read was in flight across the request (found by a
clean-clone run: `ndoctl identify` read HOLD just after its start, the sweep was taken as finished, and
it reported "no telemetry at the cruise speed" instead of the FAULT that ended it)."""

from __future__ import annotations

import threading
from multiprocessing import Pipe

from ndoarm.daemon.link import ServiceLink


class FakeLoop:
    """The loop's end of the control pipe: 'start' sets RUNNING; a status read is captured when it
    arrives and answered only once ``release`` is set (a status in flight across a request)."""

    def __init__(self, conn) -> None:
        self.conn = conn
        self.state = "HOLD"
        self.status_seen = threading.Event()
        self.release = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        held = None
        while True:
            msg = self.conn.recv()
            if msg[0] == "status":
                st = {"state": self.state}
                if held is None and not self.release.is_set():
                    held = (msg[1], st)
                    self.status_seen.set()
                    threading.Thread(target=self._answer_later, args=(held,), daemon=True).start()
                    continue
                self.conn.send(("ans", msg[1], True, st))
            elif msg[0] == "req":
                if msg[2] == "start":
                    self.state = "RUNNING"
                self.conn.send(("ans", msg[1], True, {"state": self.state}))

    def _answer_later(self, held) -> None:
        self.release.wait(10)
        self.conn.send(("ans", held[0], True, held[1]))


def test_a_status_read_after_a_request_sees_it_though_another_read_was_in_flight():
    service_end, loop_end = Pipe()
    bulk_a, _bulk_b = Pipe()
    loop = FakeLoop(loop_end)
    link = ServiceLink(service_end, bulk_a, on_lost=lambda: None)
    other: list = []
    t = threading.Thread(target=lambda: other.append(link.snapshot("status")))
    t.start()  # another client's status read: asked while HOLD, answered after the start
    assert loop.status_seen.wait(10)
    assert link.call("start")["state"] == "RUNNING"
    loop.release.set()
    t.join(10)
    assert other == [{"state": "HOLD"}]  # it was asked before the start: HOLD is its honest answer
    assert link.snapshot("status")["state"] == "RUNNING"  # but a read after the start sees the start
