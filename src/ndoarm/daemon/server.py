"""The control socket's server (in ndod's service process): peer credentials (root, the daemon's own uid,
or a member of the configured group), JSON lines validated before they reach a handler, streams, the
binary body of a ``load``.

No client can lock the others out: at most MAX_CLIENTS connections are served, each paced to RATE_PER_S
requests (a setpoint costs SETPOINT_COST of one, decided from the parsed command) and closed after
IDLE_TIMEOUT_S of silence; when every slot is taken, the longest-idle connection gives way to a new one
(daemon/slots.py); every answer and stream line must leave within SEND_TIMEOUT_S, or the reader that
stalls is dropped. Only when every slot is busy with a request of its own does a new connection go to
the overflow thread (an ``estop`` is carried out, anything else is answered ``busy``)."""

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

import numpy as np

from ndoarm.daemon.overflow import OVERFLOW_QUEUE, OverflowDesk, _error
from ndoarm.daemon.slots import Pacer, Reader, Session, Slots
from ndoarm.ipc import (
    IDLE_TIMEOUT_S,
    MAX_CLIENTS,
    MAX_LINE,
    IpcError,
    _clean,
    _peer_groups,
    make_dir,
    peer_credentials,
)
from ndoarm.ipc.requests import validate

RATE_PER_S = 200.0  # requests per second per connection, sustained (CHOSEN)
RATE_BURST = 50.0  # and in a burst (CHOSEN)
SETPOINT_COST = (
    0.2  # a streaming setpoint costs this much of a request: 1000 /s, one per 1 kHz cycle (CHOSEN)
)
SEND_TIMEOUT_S = 5.0  # an answer or stream line must leave within this, else the reader is dropped (CHOSEN)
BODY_TIMEOUT_S = 60.0  # a binary body (load) must arrive within this once announced (CHOSEN)


class Server:
    """Accepts clients on ``path`` and answers each request with ``handler(cmd, args, session)``
    (session: the connection's ``Session``, None on the overflow path); a handler that returns an iterator
    streams: each item is sent as one line until it ends or the client leaves. A ``load`` with a binary
    body reaches the handler with ``args["binary"]`` a float64 array (rows, columns)."""

    def __init__(
        self,
        path: str | Path,
        handler: Callable[..., Any],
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
        self.slots = Slots(MAX_CLIENTS)
        self.clock: Callable[[], float] = time.monotonic  # the pacing's clock (a test freezes it)
        self.stopped = threading.Event()
        self.overflow: queue.Queue[socket.socket] = queue.Queue(OVERFLOW_QUEUE)
        self.counters = {
            "accepted": 0,
            "refused": 0,
            "requests": 0,
            "errors": 0,
            "overflow": 0,
            "paced": 0,
            "evicted": 0,
            "stalled": 0,
        }

    @property
    def clients(self) -> int:
        return len(self.slots)

    def allowed(self, pid: int, uid: int, gid: int) -> bool:
        if uid in (0, self.uid):
            return True
        return self.gid is not None and (gid == self.gid or self.gid in _peer_groups(pid))

    # -- life cycle -----------------------------------------------------------------------------------

    def bind(self) -> None:
        """Create the socket (0660, in a directory only its owner can write) and listen; no thread yet,
        so that ndod can fork its service process after this."""
        self.sock = listen(self.path, self.gid)

    def serve(self) -> None:
        threading.Thread(target=self._accept_loop, name="ndod-ipc", daemon=True).start()
        desk = OverflowDesk(self.overflow, self.stopped, self.answer, send_line)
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
                send_line(conn, _error("permission_denied", f"uid {uid} may not command this daemon"))
                conn.close()
                continue
            session = Session(conn, pid=pid)
            admitted, victim = self.slots.admit(session)
            if victim is not None:
                self.counters["evicted"] += 1
                idle = self.slots.clock() - victim.t_active
                self.log.info("ipc_idle_closed", pid=victim.pid, idle_s=round(idle, 3))
                give_way(victim, idle)
            if not admitted:
                self.counters["overflow"] += 1
                try:
                    self.overflow.put_nowait(conn)
                except queue.Full:
                    send_line(conn, _error("busy", f"more than {MAX_CLIENTS} clients"))
                    conn.close()
                continue
            self.counters["accepted"] += 1
            threading.Thread(target=self._client, args=(session,), daemon=True).start()

    def _client(self, s: Session) -> None:
        conn = s.conn
        conn.settimeout(IDLE_TIMEOUT_S)
        pacer = Pacer(RATE_PER_S, RATE_BURST, lambda: self.clock())
        reader = Reader(conn, lambda: self.slots.touch(s))
        try:
            while not self.stopped.is_set():
                try:
                    line = reader.line()
                except IpcError as exc:  # too long
                    send_line(conn, _error(exc.code, exc.message))
                    return
                if line is None or not self.slots.begin(s):
                    return  # closed, idle too long, or it gave way to a new client meanwhile
                try:
                    if not self._serve(s, reader, pacer, line):
                        return
                finally:
                    self.slots.end(s)
        finally:
            conn.close()
            self.slots.release(s)

    def _serve(self, s: Session, reader: Reader, pacer: Pacer, line: bytes) -> bool:
        """One request: parsed, paced by what it is, its body read (a binary load), answered. False when
        the connection is to end."""
        self.counters["requests"] += 1
        try:
            cmd, args, rid = parse(line)
        except IpcError as exc:
            self.counters["errors"] += 1
            cmd, args, rid, err = "", {}, None, _error(exc.code, exc.message)
            if _announces_body(line):  # its body follows, unread: nothing after it can be trusted
                reply(s.conn, err)
                return False
        else:
            err = None
        wait = pacer.charge(SETPOINT_COST if cmd == "setpoint" else 1.0)
        if wait > 0.0:  # a flood waits, it is not served faster
            self.counters["paced"] += 1
            time.sleep(wait)
        if err is None and cmd == "load" and "binary" in args:
            rows, cols = args["binary"]["rows"], args["binary"]["columns"]
            body = reader.exactly(rows * cols * 8, BODY_TIMEOUT_S)
            if body is None:
                self.counters["errors"] += 1
                msg = f"load: the announced {rows * cols * 8} bytes did not come within {BODY_TIMEOUT_S:g} s"
                reply(s.conn, _error("bad_request", msg, rid))
                return False
            args = {**args, "binary": np.frombuffer(body, dtype="<f8").reshape(rows, cols)}
        out = err if err is not None else self.dispatch(cmd, args, rid, s)
        result = out.get("result")
        if not isinstance(result, Iterator):
            return reply(s.conn, out)
        if send_stream(s.conn, out, result, self.stopped) == "stalled":
            self.counters["stalled"] += 1
            self.log.info("ipc_stream_dropped", reason="reader stalled", send_timeout_s=SEND_TIMEOUT_S)
        return False

    def dispatch(self, cmd: str, args: dict[str, Any], rid: Any, session: Session | None) -> dict[str, Any]:
        try:
            return {"ok": True, "id": rid, "result": self.handler(cmd, args, session)}
        except IpcError as exc:
            self.counters["errors"] += 1
            return _error(exc.code, exc.message, rid)
        except Exception as exc:  # a bug must not kill the socket thread or the daemon
            self.counters["errors"] += 1
            self.log.exception("ipc_handler_error")
            return _error("internal", f"{type(exc).__name__}: {exc}", rid)

    def answer(self, line: bytes) -> dict[str, Any]:
        """One request line answered without a connection of its own (the overflow desk's estop)."""
        self.counters["requests"] += 1
        try:
            cmd, args, rid = parse(line)
        except IpcError as exc:
            self.counters["errors"] += 1
            return _error(exc.code, exc.message)
        return self.dispatch(cmd, args, rid, None)


def _announces_body(line: bytes) -> bool:
    """Whether a refused request line announced a binary body (``args.binary``)."""
    try:
        req = json.loads(line)
    except (ValueError, RecursionError):
        return False
    return isinstance(req, dict) and isinstance(req.get("args"), dict) and "binary" in req["args"]


def parse(line: bytes) -> tuple[str, dict[str, Any], Any]:
    """(cmd, args, id) of a request line, else IpcError."""
    if len(line) > MAX_LINE:
        raise IpcError("too_long", f"request line over {MAX_LINE} bytes")
    try:
        req = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise IpcError("bad_json", f"not a JSON line: {str(exc)[:120]}") from None
    return validate(req)


def _line(obj: dict[str, Any]) -> bytes:
    return (json.dumps(_clean(obj), allow_nan=False) + "\n").encode()


def send_line(conn: socket.socket, obj: dict[str, Any]) -> bool:
    try:
        conn.sendall(_line(obj))
        return True
    except OSError:
        return False


def reply(conn: socket.socket, obj: dict[str, Any]) -> bool:
    """An answer, which must leave within SEND_TIMEOUT_S (a client that does not read is dropped)."""
    conn.settimeout(SEND_TIMEOUT_S)
    try:
        return send_line(conn, obj)
    finally:
        with contextlib.suppress(OSError):
            conn.settimeout(IDLE_TIMEOUT_S)


def send_stream(
    conn: socket.socket, out: dict[str, Any], items: Iterator[Any], stopped: threading.Event
) -> str:
    """A stream: its first item answers the request, the rest follow line by line, each within
    SEND_TIMEOUT_S. How it ended: "stalled" (the reader stopped reading), "gone", "ended" or "stopped"."""
    try:
        conn.settimeout(SEND_TIMEOUT_S)
        for i, item in enumerate(items):
            if stopped.is_set():
                return "stopped"
            try:
                conn.sendall(_line({**out, "result": item} if i == 0 else item))
            except TimeoutError:
                return "stalled"
            except OSError:
                return "gone"
        return "ended"
    finally:
        close = getattr(items, "close", None)
        if close is not None:
            close()


def give_way(s: Session, idle: float) -> None:
    """Close the longest-idle connection for a new one, with a line telling it why if its socket takes
    it at once (never waiting: this runs in the accept thread)."""
    msg = _error(
        "idle_closed",
        f"closed after {idle:.1f} s idle: all {MAX_CLIENTS} client slots were taken and this connection"
        " was the longest idle (connect again to go on)",
    )
    with contextlib.suppress(OSError):
        s.conn.send(_line(msg), socket.MSG_DONTWAIT)
    with contextlib.suppress(OSError):
        s.conn.shutdown(socket.SHUT_RDWR)  # wakes its thread's recv; that thread closes it


def listen(path: Path, gid: int | None) -> socket.socket:
    """The listening socket: 0660, in a directory only its owner can write (a stale one replaced)."""
    make_dir(path.parent)
    if path.exists() or path.is_symlink():
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(str(path))
            raise IpcError("in_use", f"{path}: another ndod is answering on this socket")
        except (ConnectionRefusedError, FileNotFoundError):
            path.unlink()  # a stale socket of a dead daemon
        finally:
            probe.close()
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
    old = os.umask(0o117)  # created 0660: never world-accessible, not even for a moment
    try:
        s.bind(str(path))
    finally:
        os.umask(old)
    os.chmod(path, 0o660)
    if gid is not None:
        with contextlib.suppress(PermissionError):
            os.chown(path, -1, gid)
    s.listen(512)
    s.settimeout(0.2)
    return s
