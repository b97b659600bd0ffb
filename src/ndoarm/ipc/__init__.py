"""The control socket's protocol, both ends share it: where the socket lives (one function for ndod and
ndoctl), which directories may hold it, peer credentials, and the client; requests and their validation:
schema.py.

A Unix stream socket (no TCP listener), mode 0660, in a directory only its owner (root or the daemon's
user) can write; the server checks its clients' credentials (daemon/server.py) and the client checks the
server's before it believes an answer. JSON lines with a size limit; no request names a file: ndoctl reads
trajectory files and writes recordings itself.

Request:  {"cmd": "start", "args": {"trajectory": "paper"}, "id": 7}
Replies:  {"ok": true, "id": 7, "result": {...}}
          {"ok": false, "id": 7, "error": {"code": "bad_state", "message": "start needs HOLD, ..."}}
Streams (``record``): the first reply, then one {"n": N, "rows_b64": "...", "lost": n} line per batch
(N rows of float64, little-endian, base64).
A binary body (``load``): {"cmd": "load", "args": {"name": "x", "binary": {"rows": N, "columns": C}}}
then, right after its newline, N * C float64 little-endian, row by row: t, q1..q3[, qd1..3[, qdd1..3]]
(C = 4, 7 or 10). A JSON line is capped at MAX_LINE; a body at MAX_WAYPOINTS rows of 10 columns (24 MB).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import socket
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ndoarm.ipc.schema import (  # noqa: F401 (the protocol's names, one import for both ends)
    BODY_COLUMNS,
    MAX_DURATION_S,
    MAX_WAYPOINTS,
    IpcError,
)

MAX_LINE = 16 * 1024 * 1024  # bytes per request line (CHOSEN; waypoints at the bound come as a binary body)
MAX_CLIENTS = 32  # connections served at once; more get one request's worth of attention (estop)
IDLE_TIMEOUT_S = 10.0  # an idle connection is closed after this (CHOSEN)
DAEMON_USER = "ndoarm"  # the shipped unit's User=: a server running as this user is believed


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


SYSTEM_DIR = Path("/run/ndod")  # the unit's RuntimeDirectory=ndod


def socket_path_for(channel: str, client: bool = False) -> Path:
    """Where ndod listens and ndoctl looks, for one bus (the one place that decides, for both):
    $RUNTIME_DIRECTORY/CHANNEL.sock under systemd (the unit's RuntimeDirectory=ndod: /run/ndod); else
    /run/ndod/CHANNEL.sock for root, and for a client when that socket exists (an operator in
    ``ipc.group`` reaching the system daemon); else $XDG_RUNTIME_DIR/ndod/CHANNEL.sock, or
    /tmp/ndod-UID/CHANNEL.sock (a directory that ``check_dir`` refuses unless this user made it)."""
    rd = os.environ.get("RUNTIME_DIRECTORY")
    if rd:
        return Path(rd.split(":")[0]) / f"{channel}.sock"
    system = SYSTEM_DIR / f"{channel}.sock"
    if os.getuid() == 0 or (client and system.exists()):
        return system
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    return (Path(xdg) / "ndod" if xdg else Path(f"/tmp/ndod-{os.getuid()}")) / f"{channel}.sock"


def check_dir(path: Path, owners: set[int]) -> None:
    """The socket's directory must be a real directory (no symlink) owned by one of ``owners`` that no
    one else can write: else another user could swap the socket for a fake. IpcError("unsafe_dir")."""
    try:
        st_ = os.lstat(path)
    except FileNotFoundError:
        raise IpcError("no_daemon", f"{path}: no such directory (is ndod running?)") from None
    import stat

    if not stat.S_ISDIR(st_.st_mode):
        raise IpcError("unsafe_dir", f"{path}: not a directory (a symlink or a file): refusing to use it")
    if st_.st_uid not in owners:
        raise IpcError(
            "unsafe_dir",
            f"{path}: owned by uid {st_.st_uid}, not by root or the daemon's user: refusing to use it"
            " (remove it, or set ipc.socket)",
        )
    if st_.st_mode & 0o022:
        raise IpcError(
            "unsafe_dir",
            f"{path}: mode {st_.st_mode & 0o7777:04o} lets others write to it: refusing to use it"
            " (chmod go-w, or remove it)",
        )


def make_dir(path: Path, mode: int = 0o755, owners: set[int] | None = None) -> None:
    """Create a directory (parents too) if it is missing, then check it as ``check_dir`` does (owners:
    root and this process's uid by default). The socket's is 0755: group members must reach the 0660
    socket."""
    try:
        os.mkdir(path, mode)
    except FileExistsError:
        pass
    except FileNotFoundError:
        path.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(FileExistsError):
            os.mkdir(path, mode)
    check_dir(path, {0, os.getuid()} if owners is None else owners)


def trusted_server_uids(daemon_user: str | None = DAEMON_USER) -> set[int]:
    """Whose server ndoctl believes: root, its own user, and the daemon's service user if it exists."""
    uids = {0, os.getuid()}
    if daemon_user:
        import pwd

        with contextlib.suppress(KeyError):
            uids.add(pwd.getpwnam(daemon_user).pw_uid)
    return uids


class Client:
    """One connection to ndod. Before it believes an answer it checks that the socket's directory is
    safe and that the process answering runs as a trusted uid (root, this user, the daemon's user)."""

    def __init__(self, path: str | Path, timeout: float = 10.0, trusted: set[int] | None = None) -> None:
        self.path = Path(path)
        self.timeout = timeout
        self.trusted = trusted if trusted is not None else trusted_server_uids()
        self.sock: socket.socket | None = None
        self.buf = b""
        self.n = 0

    def connect(self) -> Client:
        check_dir(self.path.parent, self.trusted)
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
        _, uid, _ = peer_credentials(s)
        if uid not in self.trusted:
            s.close()
            raise IpcError(
                "untrusted_server",
                f"{self.path}: answered by uid {uid}, not root, you or the daemon's user: not believed",
            )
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

    def raw(self, line: bytes, body: bytes | memoryview = b"") -> dict[str, Any]:
        assert self.sock is not None
        try:
            self.sock.sendall(line)
            if body:
                self.sock.sendall(body)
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
        return self.call_body(cmd, b"", **args)

    def call_body(self, cmd: str, body: bytes | memoryview, **args: Any) -> Any:
        """A request (followed by its binary body: ``load`` with ``binary``), its result. A connection
        the server closed while it was idle (``idle_closed``: every slot was taken) carried nothing out:
        it is opened again and the request sent once more."""
        for again in (True, False):
            self.n += 1
            line = (json.dumps({"cmd": cmd, "args": args, "id": self.n}) + "\n").encode()
            try:
                return _result(self.raw(line, body))
            except IpcError as exc:
                if exc.code != "idle_closed" or not again:
                    raise
            self.close()
            self.buf = b""
            self.connect()
        raise AssertionError("unreachable")

    def stream(self, cmd: str, **args: Any) -> Iterator[dict[str, Any]]:
        """A streaming request: its first answer, then every line the daemon sends until it closes."""
        first = self.call(cmd, **args)
        yield first
        assert self.sock is not None
        self.sock.settimeout(None)
        while True:
            while b"\n" not in self.buf:
                try:
                    chunk = self.sock.recv(1 << 20)
                except OSError:
                    return
                if not chunk:
                    return
                self.buf += chunk
            line, self.buf = self.buf.split(b"\n", 1)
            yield json.loads(line)


def _result(reply: dict[str, Any]) -> Any:
    if not reply.get("ok"):
        err = reply.get("error") or {}
        raise IpcError(str(err.get("code", "error")), str(err.get("message", "")))
    return reply.get("result")
