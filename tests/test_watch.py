"""ndoctl watch in a real terminal (a pty, as over SSH): the screen updates while the arm moves, and it
ends cleanly on Ctrl-C."""

from __future__ import annotations

import os
import pty
import re
import select
import signal
import subprocess
import time

from ndoarm.client import Arm

from .support import BIN, Ndod


def _read_pty(fd: int, seconds: float) -> bytes:
    out = b""
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        r, _, _ = select.select([fd], [], [], 0.1)
        if r:
            try:
                out += os.read(fd, 65536)
            except OSError:
                break
    return out


def test_watch_redraws_while_the_arm_moves_and_quits_on_ctrl_c(tmp_path):
    d = Ndod(tmp_path)
    try:
        with Arm(d.sock) as arm:
            arm.enable()
            arm.start("paper")
        master, slave = pty.openpty()
        env = {**os.environ, "TERM": "xterm-256color", "COLUMNS": "120", "LINES": "30"}
        p = subprocess.Popen(
            [str(BIN / "ndoctl"), "watch", "--socket", str(d.sock), "--rate", "10"],
            stdin=slave,
            stdout=slave,
            stderr=slave,
            env=env,
            start_new_session=True,
        )
        os.close(slave)
        out = _read_pty(master, 3.0)
        os.killpg(p.pid, signal.SIGINT)  # Ctrl-C, as the terminal sends it to the foreground group
        rc = p.wait(10)
        out += _read_pty(master, 0.3)
        os.close(master)
    finally:
        d.stop()
    text = re.sub(rb"\x1b\[[0-9;?]*[A-Za-z]", b"", out).decode(errors="replace")
    times = [float(x) for x in re.findall(r"t (\d+\.\d{3}) s", text)]
    assert rc == 0 and "Traceback" not in text, text[-2000:]
    assert len(times) >= 10 and len(set(times)) >= 5 and times == sorted(times), times  # redrawn, moving
    assert "RUNNING" in text and "shoulder" in text and "D-hat" in text
    assert b"\x1b[1A" in out  # redrawn in place (cursor up), not scrolled
