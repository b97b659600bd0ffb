"""The control socket's client slots (in ndod's service process): who holds one, since when it has been
idle, and who gives way when a new client comes and every slot is taken; the per-connection pacing; the
buffered reader of a connection's lines and binary bodies.

Idle connections cannot lock anyone out: a connection is idle while it waits for its next request (not
while a request of its own is carried out or a stream is sent to it). When all MAX_CLIENTS slots are
taken, the longest-idle connection gives way to the new one: it is told why (one line, if its socket
takes it without waiting) and closed. Only when no slot is idle does a new connection go to the overflow
desk (daemon/overflow.py: an ``estop`` is carried out, anything else is answered ``busy``)."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from ndoarm.ipc import MAX_CLIENTS, MAX_LINE, IpcError


@dataclass(eq=False)
class Session:
    """One client connection. ``values`` is the handler's own per-connection state (the setpoint step
    check's last accepted setpoint, daemon/service.py)."""

    conn: socket.socket
    pid: int = 0
    t_active: float = 0.0  # monotonic time of its last byte received or request finished
    busy: bool = False  # a request of its own is being carried out (or a stream sent)
    evicted: bool = False
    values: dict[str, Any] = field(default_factory=dict)


class Slots:
    def __init__(self, limit: int = MAX_CLIENTS, clock: Callable[[], float] = time.monotonic) -> None:
        self.limit = limit
        self.clock = clock
        self.lock = threading.Lock()
        self.live: set[Session] = set()

    def __len__(self) -> int:
        return len(self.live)

    def admit(self, s: Session) -> tuple[bool, Session | None]:
        """(admitted, the session that gave way for it, if one did)."""
        with self.lock:
            s.t_active = self.clock()
            if len(self.live) < self.limit:
                self.live.add(s)
                return True, None
            idle = [x for x in self.live if not x.busy]
            if not idle:
                return False, None
            victim = min(idle, key=lambda x: x.t_active)
            victim.evicted = True
            self.live.discard(victim)
            self.live.add(s)
            return True, victim

    def touch(self, s: Session) -> None:
        s.t_active = self.clock()

    def begin(self, s: Session) -> bool:
        """Mark ``s`` busy for one request; False if it was told to give way meanwhile (drop the request)."""
        with self.lock:
            if s.evicted:
                return False
            s.busy = True
            return True

    def end(self, s: Session) -> None:
        with self.lock:
            s.busy = False
            s.t_active = self.clock()

    def release(self, s: Session) -> None:
        with self.lock:
            self.live.discard(s)


class Pacer:
    """A token bucket: ``rate`` tokens a second up to ``burst``; ``charge(cost)`` returns how long to wait
    first (a flood waits, it is not served faster)."""

    def __init__(self, rate: float, burst: float, clock: Callable[[], float]) -> None:
        self.rate = rate
        self.burst = burst
        self.clock = clock
        self.tokens = burst
        self.t_last = clock()

    def charge(self, cost: float) -> float:
        now = self.clock()
        if now > self.t_last:  # (not before the end of the last wait: that time is credited already)
            self.tokens = min(self.burst, self.tokens + (now - self.t_last) * self.rate)
            self.t_last = now
        wait = 0.0
        if self.tokens < cost - 1e-9:  # (the epsilon: a burst of 0.2-cost requests is exactly 5 a token)
            wait = (cost - self.tokens) / self.rate
            self.tokens = cost
            self.t_last = now + wait  # the wait is credited here, not again at the next request
        self.tokens -= cost
        return wait


class Reader:
    """A connection's input: lines (at most MAX_LINE bytes) and, after a request that announces one, an
    exact number of body bytes."""

    def __init__(self, conn: socket.socket, on_bytes: Callable[[], None]) -> None:
        self.conn = conn
        self.on_bytes = on_bytes
        self.buf = bytearray()
        self.scanned = 0

    def line(self) -> bytes | None:
        """The next non-empty line; None when the connection ends (closed, idle too long, an error);
        IpcError("too_long") for a line over MAX_LINE."""
        while True:
            nl = self.buf.find(b"\n", self.scanned)
            if nl >= 0:
                line = bytes(self.buf[:nl])
                del self.buf[: nl + 1]
                self.scanned = 0
                if line.strip():
                    return line
                continue
            self.scanned = len(self.buf)
            if len(self.buf) > MAX_LINE:
                raise IpcError("too_long", f"request line over {MAX_LINE} bytes")
            try:
                chunk = self.conn.recv(1 << 20)
            except OSError:  # TimeoutError: idle for IDLE_TIMEOUT_S
                return None
            if not chunk:
                return None
            self.on_bytes()
            self.buf += chunk

    def exactly(self, n: int, timeout: float) -> bytearray | None:
        """The next ``n`` bytes (the body of a binary request), within ``timeout`` s; None if they do not
        come."""
        out = bytearray(n)
        take = min(n, len(self.buf))
        out[:take] = self.buf[:take]
        del self.buf[:take]
        self.scanned = 0
        view = memoryview(out)
        got = take
        deadline = time.monotonic() + timeout
        old = self.conn.gettimeout()
        try:
            while got < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.conn.settimeout(left)
                k = self.conn.recv_into(view[got:], n - got)
                if k == 0:
                    return None
                got += k
                self.on_bytes()
        except OSError:
            return None
        finally:
            self.conn.settimeout(old)
        return out
