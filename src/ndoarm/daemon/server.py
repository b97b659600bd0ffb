"""The control socket's server (in ndod's service process): peer credentials (root, the daemon's own uid,
or a member of the configured group), JSON lines validated before they reach a handler, streams.

An e-stop always gets through: at most MAX_CLIENTS connections are served, each closed after
IDLE_TIMEOUT_S of silence and paced to RATE_PER_S requests; any connection beyond them is given one
request's worth of attention by the overflow thread (an ``estop`` is carried out, anything else is
answered ``busy``)."""

from __future__ import annotations

import contextlib
import grp
import json
import os
import queue
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ndoarm.daemon.overflow import OVERFLOW_QUEUE, OverflowDesk, _error
from ndoarm.ipc import (
    IDLE_TIMEOUT_S,
    MAX_CLIENTS,
    MAX_LINE,
    IpcError,
    _clean,
    _peer_groups,
    make_dir,
    peer_credentials,
    validate,
)

RATE_PER_S = 200.0  # requests per second per connection, sustained (CHOSEN)
RATE_BURST = 50.0  # and in a burst (CHOSEN)
SETPOINT_COST = 0.1  # a streaming setpoint costs this much of a request: up to 2000 /s (CHOSEN)


class Server:
    """Accepts clients on ``path`` and answers each request with ``handler(cmd, args)``; a handler that
    returns an iterator streams: each item is sent as one line until it ends or the client leaves."""

    def __init__(
        self,
        path: str | Path,
        handler: Callable[[str, dict[str, Any]], Any],
        *,
        group: str | None = None,
        log: Any,
    ) -> None:
        self.path = Path(path)
        self.handler = handler
        self.log = log
        self.gid: int | None = None
        if group:
            try:
                self.gid = grp.getgrnam(group).gr_gid
            except KeyError:
                raise IpcError("config", f"ipc.group: no group named {group!r}") from None
        self.uid = os.getuid()
        self.sock: socket.socket | None = None
        self.clients = 0
        self.lock = threading.Lock()
        self.stopped = threading.Event()
        self.overflow: queue.Queue[socket.socket] = queue.Queue(OVERFLOW_QUEUE)
        self.counters = {"accepted": 0, "refused": 0, "requests": 0, "errors": 0, "overflow": 0, "paced": 0}

    def allowed(self, pid: int, uid: int, gid: int) -> bool:
        if uid in (0, self.uid):
            return True
        return self.gid is not None and (gid == self.gid or self.gid in _peer_groups(pid))

    # -- life cycle -----------------------------------------------------------------------------------

    def bind(self) -> None:
        """Create the socket (0660, in a directory only its owner can write) and listen; no thread yet,
        so that ndod can fork its service process after this."""
        make_dir(self.path.parent)
        if self.path.exists() or self.path.is_symlink():
            probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                probe.connect(str(self.path))
                raise IpcError("in_use", f"{self.path}: another ndod is answering on this socket")
            except (ConnectionRefusedError, FileNotFoundError):
                self.path.unlink()  # a stale socket of a dead daemon
            finally:
                probe.close()
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        old = os.umask(0o117)  # created 0660: never world-accessible, not even for a moment
        try:
            s.bind(str(self.path))
        finally:
            os.umask(old)
        os.chmod(self.path, 0o660)
        if self.gid is not None:
            with contextlib.suppress(PermissionError):
                os.chown(self.path, -1, self.gid)
        s.listen(512)
        s.settimeout(0.2)
        self.sock = s

    def serve(self) -> None:
        threading.Thread(target=self._accept_loop, name="ndod-ipc", daemon=True).start()
        desk = OverflowDesk(self.overflow, self.stopped, self.answer, self._send)
        threading.Thread(target=desk.run, name="ndod-ipc-overflow", daemon=True).start()
        self.log.info("ipc_listening", path=str(self.path))

    def start(self) -> None:
        self.bind()
        self.serve()

    def stop(self, unlink: bool = True) -> None:
        """Stop serving; ``unlink=False`` leaves the socket file (the daemon died: a client then hears
        "connection refused", and the next ndod replaces it)."""
        self.stopped.set()
        if self.sock is not None:
            self.sock.close()
        if unlink:
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()

    # -- connections ----------------------------------------------------------------------------------

    def _accept_loop(self) -> None:
        assert self.sock is not None
        while not self.stopped.is_set():
            try:
                conn, _ = self.sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            pid, uid, gid = peer_credentials(conn)
            if not self.allowed(pid, uid, gid):
                self.counters["refused"] += 1
                self.log.warning("ipc_refused", pid=pid, uid=uid, gid=gid)
                self._send(conn, _error("permission_denied", f"uid {uid} may not command this daemon"))
                conn.close()
                continue
            with self.lock:
                full = self.clients >= MAX_CLIENTS
                if not full:
                    self.clients += 1
            if full:
                self.counters["overflow"] += 1
                try:
                    self.overflow.put_nowait(conn)
                except queue.Full:
                    self._send(conn, _error("busy", f"more than {MAX_CLIENTS} clients"))
                    conn.close()
                continue
            self.counters["accepted"] += 1
            threading.Thread(target=self._client, args=(conn,), daemon=True).start()

    @staticmethod
    def _send(conn: socket.socket, obj: dict[str, Any]) -> bool:
        try:
            conn.sendall((json.dumps(_clean(obj), allow_nan=False) + "\n").encode())
            return True
        except OSError:
            return False

    def _client(self, conn: socket.socket) -> None:
        conn.settimeout(IDLE_TIMEOUT_S)
        buf = bytearray()
        tokens, t_last = RATE_BURST, time.monotonic()
        try:
            while not self.stopped.is_set():
                try:
                    chunk = conn.recv(1 << 20)
                except (TimeoutError, OSError):
                    return
                if not chunk:
                    return
                start = len(buf)
                buf += chunk
                while (nl := buf.find(b"\n", max(0, start - 1))) >= 0:
                    line = bytes(buf[:nl])
                    del buf[: nl + 1]
                    start = 0
                    if not line.strip():
                        continue
                    now = time.monotonic()  # pace the connection: a flood waits, it is not served faster
                    tokens = min(RATE_BURST, tokens + (now - t_last) * RATE_PER_S)
                    t_last = now
                    if tokens < 1.0:
                        self.counters["paced"] += 1
                        time.sleep((1.0 - tokens) / RATE_PER_S)
                        tokens = 1.0
                    tokens -= SETPOINT_COST if b'"setpoint"' in line[:64] else 1.0
                    if not self._respond(conn, line):
                        return
                if len(buf) > MAX_LINE:
                    self._send(conn, _error("too_long", f"request line over {MAX_LINE} bytes"))
                    return
        finally:
            conn.close()
            with self.lock:
                self.clients -= 1

    def _respond(self, conn: socket.socket, line: bytes) -> bool:
        out = self.answer(line)
        result = out.get("result")
        if not isinstance(result, Iterator):
            return self._send(conn, out)
        try:  # a stream: its first item answers the request, the rest follow line by line
            conn.settimeout(None)
            for i, item in enumerate(result):
                msg = {**out, "result": item} if i == 0 else item
                if self.stopped.is_set() or not self._send(conn, msg):
                    return False
            return False
        finally:
            close = getattr(result, "close", None)
            if close is not None:
                close()

    def answer(self, line: bytes) -> dict[str, Any]:
        self.counters["requests"] += 1
        rid = None
        try:
            if len(line) > MAX_LINE:
                raise IpcError("too_long", f"request line over {MAX_LINE} bytes")
            try:
                req = json.loads(line.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
                raise IpcError("bad_json", f"not a JSON line: {str(exc)[:120]}") from None
            cmd, args, rid = validate(req)
            return {"ok": True, "id": rid, "result": self.handler(cmd, args)}
        except IpcError as exc:
            self.counters["errors"] += 1
            return _error(exc.code, exc.message, rid)
        except Exception as exc:  # a bug must not kill the socket thread or the daemon
            self.counters["errors"] += 1
            self.log.exception("ipc_handler_error")
            return _error("internal", f"{type(exc).__name__}: {exc}", rid)
