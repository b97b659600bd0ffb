"""Client-side recording (ndoctl record): ndod streams its telemetry rows over the control socket and the
client writes its own CSV file, as the user, where the user can see it (ndod opens no path a client
names). ``record start`` runs the recorder as a detached process and ``record stop`` ends it; both find
it through a small state file in the user's runtime directory."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ndoarm.ipc import Client, IpcError, make_dir
from ndoarm.telemetry import COLUMNS, CsvWriter
from ndoarm.telemetry.mcapfile import McapWriter
from ndoarm.telemetry.wire import decode_rows


def record(
    sock: Path,
    path: Path,
    duration: float | None = None,
    stop: threading.Event | None = None,
    on_started: Callable[[], None] | None = None,
    ros2: bool = False,
) -> dict[str, Any]:
    """Stream rows from the daemon into ``path`` until ``duration``, ``stop`` or the daemon closes;
    ``ros2``: an MCAP file of ROS 2 messages (telemetry/ros2mcap.py)."""
    stop = stop or threading.Event()
    t_end = None if duration is None else time.monotonic() + duration
    with Client(sock) as c:
        names = [j["name"] for j in c.call("status")["joints"]] if ros2 else []
        stream = c.stream("record")
        head = next(stream)
        if head.get("columns") != list(COLUMNS):
            raise IpcError("bad_stream", "the daemon's telemetry columns differ from this ndoctl's")
        if ros2:
            from ndoarm.telemetry.ros2mcap import Ros2McapWriter

            writer: Any = Ros2McapWriter(path, names)
        else:
            writer = McapWriter(path) if path.suffix == ".mcap" else CsvWriter(path)
        lost = 0
        try:
            if on_started is not None:
                on_started()
            for item in stream:
                writer.write(decode_rows(item))
                lost += int(item.get("lost", 0))
                if stop.is_set() or (t_end is not None and time.monotonic() >= t_end):
                    break
        finally:
            writer.close()
    return {"path": str(path), "rows": writer.rows, "lost": lost}


def _state_file(sock: Path) -> Path:
    """In the user's runtime directory, or /tmp/ndoctl-UID: a directory only this user may write (a
    state file someone else could swap would tell ``record stop`` which process to signal)."""
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    base = Path(xdg) / "ndoctl" if xdg else Path(f"/tmp/ndoctl-{os.getuid()}")
    make_dir(base, 0o700, {os.getuid()})
    return base / f"record-{hashlib.sha1(str(sock.resolve()).encode()).hexdigest()[:12]}.json"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def start_background(sock: Path, path: Path, ros2: bool = False) -> dict[str, Any]:
    state = _state_file(sock)
    if state.exists():
        old = json.loads(state.read_text())
        if _alive(old["pid"]):
            raise IpcError("bad_state", f"already recording to {old['path']} (ndoctl record stop)")
        state.unlink()
    done = state.with_suffix(".done")
    with contextlib.suppress(FileNotFoundError):
        done.unlink()
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ndoarm.cli",
            "record",
            "run",
            str(path),
            "--socket",
            str(sock),
            "--done",
            str(done),
            *(["--ros2"] if ros2 else []),
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # survives the shell that started it, like the daemon's own recording did
    )
    assert p.stdout is not None
    first = p.stdout.readline().decode().strip()  # "recording" once subscribed, else the error
    if first != "recording":
        p.wait(5)
        raise IpcError("record_failed", first or f"the recorder exited ({p.returncode})")
    state.write_text(json.dumps({"pid": p.pid, "path": str(path)}))
    return {"path": str(path)}


def stop_background(sock: Path, timeout: float = 10.0) -> dict[str, Any]:
    state = _state_file(sock)
    if not state.exists():
        raise IpcError("bad_state", "not recording")
    info = json.loads(state.read_text())
    done = state.with_suffix(".done")
    with contextlib.suppress(ProcessLookupError):
        os.kill(info["pid"], signal.SIGTERM)
    t_end = time.monotonic() + timeout
    while not done.exists() and time.monotonic() < t_end:
        time.sleep(0.02)
    state.unlink()
    if not done.exists():
        raise IpcError("record_failed", f"the recorder (pid {info['pid']}) did not finish {info['path']}")
    res = json.loads(done.read_text())
    done.unlink()
    return res


def run_foreground(
    sock: Path, path: Path, duration: float | None, done: Path | None, ros2: bool = False
) -> dict[str, Any]:
    """``ndoctl record run``: until SIGTERM / SIGINT / ``duration``. Prints "recording" once subscribed
    (what ``start_background`` waits for); the result also goes to ``done``."""
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())

    def started() -> None:
        sys.stdout.write("recording\n")
        sys.stdout.flush()

    res = record(sock, path, duration, stop, started, ros2)
    if done is not None:
        tmp = done.with_suffix(".tmp")
        tmp.write_text(json.dumps(res))
        tmp.replace(done)
    return res
