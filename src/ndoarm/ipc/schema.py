"""The control socket's protocol values both ends share, light to import (ndoctl's start-up): the bounds of
a trajectory the clients check before they send one, and the protocol's error. The requests' schema and
their validation, on the config's machinery: ipc/requests.py (the daemon's side)."""

from __future__ import annotations

# the daemon's bounds of one trajectory (daemon/plans.py holds the same; tests/test_sockets.py checks it):
# clients check them before sending
MAX_WAYPOINTS = 300_000  # rows of one waypoint set (CHOSEN: a 1 kHz file of 300 s)
MAX_DURATION_S = 600.0  # one trajectory (CHOSEN)
BODY_COLUMNS = (4, 7, 10)  # t, q[, qd[, qdd]]


class IpcError(Exception):
    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
