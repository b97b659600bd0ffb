"""Helpers for the benches that run ndod as a process: start it on a config fragment, drive ndoctl."""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]


def ctl(sock: Path, *args: str) -> dict:
    """``ndoctl ARGS --json``: its answer, or {"ok": False, ...} with its stderr."""
    p = subprocess.run(
        [str(BIN / "ndoctl"), *args, "--json", "--socket", str(sock)], capture_output=True, text=True
    )
    try:
        return json.loads(p.stdout)
    except ValueError:
        return {"ok": False, "error": {"message": p.stderr.strip()}}


@contextlib.contextmanager
def ndod(config_extra: str, *args: str, prefix: str = "bench-ndod-") -> Iterator[tuple[Path, Path]]:
    """ndod on configs/sim.yaml plus ``config_extra``, up and answering: yields (socket, tmp dir)."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix))
    sock = tmp / "ndod.sock"
    cfg = tmp / "bench.yaml"
    cfg.write_text(f"extends: {ROOT / 'configs' / 'sim.yaml'}\n{config_extra}")
    log = (tmp / "ndod.log").open("w")
    d = subprocess.Popen(
        [str(BIN / "ndod"), "--config", str(cfg), "--socket", str(sock), *args],
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        for _ in range(300):
            if sock.exists() and ctl(sock, "status").get("ok"):
                break
            time.sleep(0.1)
        yield sock, tmp
    finally:
        d.terminate()
        d.wait(10)
        log.close()
