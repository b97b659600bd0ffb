"""Helpers the test modules share: ndod as a process (``Ndod``), ndoctl in-process (``run``), raw socket
lines (``_raw``), the spy on a python-can bus (``Spy``)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import can

from ndoarm.cli import main as ndoctl
from ndoarm.ipc import Client, IpcError

from .conftest import CONFIGS


class Spy(can.Listener):
    """Every frame a bus instance sees."""

    def __init__(self) -> None:
        self.frames: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.frames.append(msg)


BIN = Path(sys.executable).parent


def _config(tmp: Path, throttle: bool = False, extra: str = "") -> Path:
    p = tmp / "test-sim.yaml"
    p.write_text(
        f"extends: {CONFIGS / 'sim.yaml'}\n"
        f"timing: {{throttle: {str(throttle).lower()}}}\n"
        "safety: {approach_speed: 2.0}\n" + extra
    )
    return p


class Ndod:
    def __init__(
        self,
        tmp: Path,
        env: dict[str, str] | None = None,
        throttle: bool = False,
        pacing: str | None = None,
        yaml: str = "",
        args: tuple[str, ...] = (),
    ) -> None:
        self.sock = tmp / "ndod.sock"
        self.cfg = _config(tmp, throttle, yaml)
        self.log = (tmp / "ndod.log").open("w")
        extra = [*(["--pacing", pacing] if pacing else []), *args]
        self.proc = subprocess.Popen(
            [str(BIN / "ndod"), "--config", str(self.cfg), "--socket", str(self.sock), *extra],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            env={**os.environ, **(env or {})},
        )
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end:
            if self.sock.exists():
                try:
                    with Client(self.sock) as c:
                        if all(j["reply_age_cycles"] is not None for j in c.call("status")["joints"]):
                            return
                except IpcError:
                    pass
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise RuntimeError(f"ndod did not come up: {(tmp / 'ndod.log').read_text()[-2000:]}")

    def ctl(self, *args: str) -> list[str]:
        return [*args, "--socket", str(self.sock)]

    def status(self) -> dict:
        with Client(self.sock) as c:
            return c.call("status")

    def wait_state(self, state: str, timeout: float = 60) -> None:
        t_end = time.monotonic() + timeout
        while self.status()["state"] != state:
            if time.monotonic() > t_end:
                raise AssertionError(f"state {self.status()['state']} != {state}")
            time.sleep(0.05)

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        return self.proc.returncode


def run(capsys, argv: list[str]) -> tuple[int, str, str]:
    rc = ndoctl(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def _raw(path: Path, data: bytes, timeout: float = 5.0) -> list[dict]:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    s.connect(str(path))
    try:
        s.sendall(data)
        s.shutdown(socket.SHUT_WR)
        buf = b""
        while True:
            try:
                chunk = s.recv(65536)
            except TimeoutError:
                break
            if not chunk:
                break
            buf += chunk
    finally:
        s.close()
    return [json.loads(x) for x in buf.splitlines() if x.strip()]
