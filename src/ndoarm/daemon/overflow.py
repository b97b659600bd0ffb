"""The e-stop's way in when every client slot is taken: one thread watches all the extra connections at
once (a selector); each may send one request within OVERFLOW_READ_S; an ``estop`` is carried out,
anything else (or silence) is answered ``busy``."""

from __future__ import annotations

import json
import queue
import selectors
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from ndoarm.ipc import MAX_CLIENTS

OVERFLOW_QUEUE = 256  # connections waiting for the overflow thread; beyond, closed at once
OVERFLOW_READ_S = 0.5  # how long a connection may take to send its one request (CHOSEN)
URGENT = ("estop",)  # what the overflow thread carries out


def _error(code: str, message: str, rid: Any = None) -> dict[str, Any]:
    return {"ok": False, "id": rid, "error": {"code": code, "message": message}}


class OverflowDesk:
    def __init__(
        self,
        connections: queue.Queue[socket.socket],
        stopped: threading.Event,
        answer: Callable[[bytes], dict[str, Any]],
        send: Callable[[socket.socket, dict[str, Any]], bool],
    ) -> None:
        self.queue = connections
        self.stopped = stopped
        self.answer = answer
        self.send = send

    def run(self) -> None:
        """Connections beyond MAX_CLIENTS, all at once (a selector): each may send one request within
        OVERFLOW_READ_S; an e-stop is carried out, anything else (or silence) is answered ``busy``."""
        sel = selectors.DefaultSelector()
        pending: dict[Any, tuple[float, bytearray]] = {}
        busy = _error("busy", f"more than {MAX_CLIENTS} clients: only {', '.join(URGENT)} is served")

        def done(conn: socket.socket, reply: dict[str, Any]) -> None:
            sel.unregister(conn)
            del pending[conn]
            conn.setblocking(True)
            conn.settimeout(1.0)
            self.send(conn, reply)
            conn.close()

        while not self.stopped.is_set():
            try:  # block for a new connection only while none is pending
                conn = self.queue.get(timeout=0.0 if pending else 0.2)
                while True:
                    conn.setblocking(False)
                    pending[conn] = (time.monotonic() + OVERFLOW_READ_S, bytearray())
                    sel.register(conn, selectors.EVENT_READ)
                    conn = self.queue.get_nowait()
            except queue.Empty:
                pass
            if not pending:
                continue
            for key, _ in sel.select(timeout=0.002):
                conn = key.fileobj
                _, buf = pending[conn]
                try:
                    chunk = conn.recv(4096)
                except OSError:
                    chunk = b""
                buf += chunk
                if b"\n" in buf:
                    line = bytes(buf.split(b"\n", 1)[0])
                    try:
                        cmd = json.loads(line).get("cmd")
                    except (ValueError, AttributeError, RecursionError):
                        cmd = None
                    done(conn, self.answer(line) if cmd in URGENT else busy)
                elif not chunk or len(buf) > 4096:
                    done(conn, busy)
            now = time.monotonic()
            for conn in [c for c, (deadline, _) in pending.items() if deadline < now]:
                done(conn, busy)
