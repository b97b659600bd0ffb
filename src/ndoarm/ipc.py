"""The control socket: a Unix stream socket (no TCP listener), mode 0660, peer credentials checked
(root, the daemon's own uid, or a member of the configured group), JSON lines with a size limit, every
request validated before it reaches the daemon.

Request:  {"cmd": "start", "args": {"trajectory": "paper"}, "id": 7}
Replies:  {"ok": true, "id": 7, "result": {...}}
          {"ok": false, "id": 7, "error": {"code": "bad_state", "message": "start needs HOLD, ..."}}
"""

from __future__ import annotations

import contextlib
import grp
import json
import math
import os
import socket
import struct
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

MAX_LINE = 64 * 1024  # bytes per request line
MAX_CLIENTS = 16
IDLE_TIMEOUT_S = 60.0

# cmd -> {arg: (type, required)}
SCHEMA: dict[str, dict[str, tuple[type, bool]]] = {
    "status": {},
    "enable": {},
    "disable": {},
    "start": {"trajectory": (str, False)},
    "stop": {},
    "estop": {},
    "reset": {},
    "load": {"path": (str, True), "name": (str, False)},
    "list": {},
    "stats": {},
    "record_start": {"path": (str, True)},
    "record_stop": {},
    "ping": {},
}


class IpcError(Exception):
    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def validate(req: Any) -> tuple[str, dict[str, Any], Any]:
    """(cmd, args, id) of a well-formed request, else IpcError naming what is wrong."""
    if not isinstance(req, dict):
        raise IpcError("bad_request", f"a request is a JSON object, got {type(req).__name__}")
    unknown = sorted(set(req) - {"cmd", "args", "id"})
    if unknown:
        raise IpcError("bad_request", f"unknown field {unknown[0]!r} (fields: cmd, args, id)")
    rid = req.get("id")
    if rid is not None and (isinstance(rid, bool) or not isinstance(rid, int | str)):
        raise IpcError("bad_request", "id must be an integer or a string")
    cmd = req.get("cmd")
    if not isinstance(cmd, str):
        raise IpcError("bad_request", "cmd must be a string")
    if cmd not in SCHEMA:
        raise IpcError("unknown_command", f"unknown cmd {cmd[:40]!r}; expected one of {', '.join(SCHEMA)}")
    args = req.get("args", {})
    if args is None:
        args = {}
    if not isinstance(args, dict):
        raise IpcError("bad_request", f"args must be an object, got {type(args).__name__}")
    schema = SCHEMA[cmd]
    for k, v in args.items():
        if k not in schema:
            allowed = ", ".join(schema) or "none"
            raise IpcError("bad_argument", f"{cmd}: unknown argument {str(k)[:40]!r} (allowed: {allowed})")
        typ, _ = schema[k]
        if not isinstance(v, typ) or isinstance(v, bool):
            raise IpcError("bad_argument", f"{cmd}: {k} must be a {typ.__name__}, got {type(v).__name__}")
        if typ is str and (not v or len(v) > 4096 or "\0" in v):
            raise IpcError(
                "bad_argument", f"{cmd}: {k} must be a non-empty string without NUL, <= 4096 chars"
            )
    for k, (_, required) in schema.items():
        if required and k not in args:
            raise IpcError("bad_argument", f"{cmd}: missing argument {k!r}")
    if cmd in ("load", "record_start") and not os.path.isabs(args["path"]):
        raise IpcError(
            "bad_argument", f"{cmd}: path must be absolute (ndoctl resolves it), got {args['path']!r}"
        )
    return cmd, args, rid


def _clean(x: Any) -> Any:
    """JSON has no NaN / inf: send null."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


def peer_credentials(conn: socket.socket) -> tuple[int, int, int]:
    """(pid, uid, gid) of the process at the other end (SO_PEERCRED)."""
    raw = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    return struct.unpack("3i", raw)


def _peer_groups(pid: int) -> set[int]:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("Groups:"):
                return {int(g) for g in line.split()[1:]}
    except (OSError, ValueError):
        pass
    return set()


class Server:
    """Accepts clients on ``path`` and answers each request with ``handler(cmd, args)``."""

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
        self.counters = {"accepted": 0, "refused": 0, "requests": 0, "errors": 0}

    def allowed(self, pid: int, uid: int, gid: int) -> bool:
        if uid in (0, self.uid):
            return True
        return self.gid is not None and (gid == self.gid or self.gid in _peer_groups(pid))

    def start(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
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
        s.listen(64)
        s.settimeout(0.2)
        self.sock = s
        threading.Thread(target=self._accept_loop, name="ndod-ipc", daemon=True).start()
        self.log.info("ipc_listening", path=str(self.path))

    def stop(self) -> None:
        self.stopped.set()
        if self.sock is not None:
            self.sock.close()
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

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
                self._send(
                    conn,
                    {
                        "ok": False,
                        "error": {
                            "code": "permission_denied",
                            "message": f"uid {uid} may not command this daemon",
                        },
                    },
                )
                conn.close()
                continue
            with self.lock:
                if self.clients >= MAX_CLIENTS:
                    self._send(
                        conn,
                        {
                            "ok": False,
                            "error": {"code": "busy", "message": f"more than {MAX_CLIENTS} clients"},
                        },
                    )
                    conn.close()
                    continue
                self.clients += 1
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
        buf = b""
        try:
            while not self.stopped.is_set():
                try:
                    chunk = conn.recv(65536)
                except (TimeoutError, OSError):
                    return
                if not chunk:
                    return
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    if line.strip() and not self._send(conn, self.answer(line)):
                        return
                if len(buf) > MAX_LINE:
                    self._send(
                        conn,
                        {
                            "ok": False,
                            "error": {"code": "too_long", "message": f"request line over {MAX_LINE} bytes"},
                        },
                    )
                    return
        finally:
            conn.close()
            with self.lock:
                self.clients -= 1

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
            return {"ok": False, "id": rid, "error": {"code": exc.code, "message": exc.message}}
        except Exception as exc:  # a bug must not kill the socket thread or the daemon
            self.counters["errors"] += 1
            self.log.exception("ipc_handler_error")
            return {
                "ok": False,
                "id": rid,
                "error": {"code": "internal", "message": f"{type(exc).__name__}: {exc}"},
            }


class Client:
    def __init__(self, path: str | Path, timeout: float = 10.0) -> None:
        self.path = Path(path)
        self.timeout = timeout
        self.sock: socket.socket | None = None
        self.buf = b""
        self.n = 0

    def connect(self) -> Client:
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.settimeout(self.timeout)
        try:
            s.connect(str(self.path))
        except FileNotFoundError:
            s.close()
            raise IpcError("no_daemon", f"no daemon socket at {self.path} (is ndod running?)") from None
        except ConnectionRefusedError:
            s.close()
            raise IpcError("no_daemon", f"{self.path}: connection refused (ndod is not running)") from None
        except PermissionError:
            s.close()
            raise IpcError(
                "permission_denied", f"{self.path}: permission denied (join the daemon's group)"
            ) from None
        self.sock = s
        return self

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
            self.sock = None

    def __enter__(self) -> Client:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def raw(self, line: bytes) -> dict[str, Any]:
        assert self.sock is not None
        try:
            self.sock.sendall(line)
            while b"\n" not in self.buf:
                chunk = self.sock.recv(65536)
                if not chunk:
                    raise IpcError("no_daemon", "the daemon closed the connection")
                self.buf += chunk
        except TimeoutError:
            raise IpcError("timeout", f"no answer from the daemon within {self.timeout:g} s") from None
        except (BrokenPipeError, ConnectionResetError):
            # the daemon may have refused us (peer credentials, too many clients) before we spoke
            with contextlib.suppress(OSError):
                self.buf += self.sock.recv(65536)
            if b"\n" not in self.buf:
                raise IpcError("no_daemon", "the daemon closed the connection") from None
        reply, self.buf = self.buf.split(b"\n", 1)
        return json.loads(reply)

    def call(self, cmd: str, **args: Any) -> Any:
        self.n += 1
        reply = self.raw((json.dumps({"cmd": cmd, "args": args, "id": self.n}) + "\n").encode())
        if not reply.get("ok"):
            err = reply.get("error") or {}
            raise IpcError(str(err.get("code", "error")), str(err.get("message", "")))
        return reply.get("result")
