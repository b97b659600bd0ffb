"""Hardware-in-the-loop fixtures: ndod, ndo-simarm and ndoctl as separate processes on a real SocketCAN
bus (vcan0), natively or inside the qemu guest of tools/vcan-guest.sh (`make hil` picks). Every process
is stopped by the fixtures whatever the test did."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import can
import pytest

from ndoarm.client import Arm, ArmError

from ..support import Spy, until

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
VCAN = os.environ.get("NDOARM_HIL_CHANNEL", "vcan0")
ACCEL = os.environ.get("VMCAN_ACCEL", "native")  # set by tools/vcan-guest.sh inside the guest
SLOW = ACCEL == "tcg"  # software emulation: Python is 15-40x slower, frames take ~2 ms
T_START = 240.0 if SLOW else 30.0  # seconds a process may take to come up
# a lockstep arm goes on alone after this much host silence; in an emulated guest a live daemon can stall
# for seconds while another process starts, which must not shift the arm's clock against the daemon's
IDLE_ADVANCE_S = 60.0 if SLOW else 5.0
# how often a wait polls the daemon; an emulated guest has two vCPUs shared by ndod, ndo-simarm and this
POLL_S = 0.5 if SLOW else 0.1
SENTINEL_ID = 0x1FFFFFF0  # extended: no daemon's or arm's filter takes it (spy_caught_up)


def pytest_configure(config: pytest.Config) -> None:
    if not Path(f"/sys/class/net/{VCAN}").exists():
        raise pytest.UsageError(
            f"tests/hil need a SocketCAN interface {VCAN}; run them with `make hil`"
            " (native vcan0, or a qemu guest)"
        )


class Proc:
    def __init__(self, name: str, argv: list[str], log: Path) -> None:
        self.name = name
        self.log_path = log
        self.log = log.open("w")
        self.p = subprocess.Popen(argv, stdout=self.log, stderr=subprocess.STDOUT, cwd=ROOT)

    def alive(self) -> bool:
        return self.p.poll() is None

    def text(self) -> str:
        self.log.flush()
        return self.log_path.read_text()

    def signal(self, sig: int) -> None:
        if self.alive():
            self.p.send_signal(sig)

    def stop(self, timeout: float = 30.0) -> int:
        if self.alive():
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait()
        self.log.close()
        return self.p.returncode


class Hil:
    """The processes of one test. Commands go through ndoctl (a process each, as an operator runs them);
    the waits poll the daemon through the Python client in this process instead, because in an emulated
    guest each ndoctl start costs seconds of CPU that ndod and ndo-simarm need. The bus is watched (the
    ``spy``) only by the tests that call ``watch_bus()``: the listener thread is CPU as well."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: list[Proc] = []
        # sockets on a local filesystem (the guest shares the work tree over 9p, which has no sockets)
        self.sockdir = Path(tempfile.mkdtemp(prefix="ndoarm-hil-", dir="/tmp"))
        self.sock = self.sockdir / "ndod.sock"
        self.bus = can.Bus(interface="socketcan", channel=VCAN, receive_own_messages=False)
        self.spy = Spy()
        self._sentinels = 0
        self.notifier: can.Notifier | None = None

    def watch_bus(self) -> Spy:
        """Start recording every frame on the bus into ``spy.frames`` (from now on)."""
        if self.notifier is None:
            self.notifier = can.Notifier(self.bus, [self.spy], timeout=0.05)
        return self.spy

    def config(
        self,
        extra: str = "",
        idle_advance_s: float = IDLE_ADVANCE_S,
        replies_timeout_s: float | None = None,
        top: str = "",
    ) -> Path:
        """A vcan config for the test; ``extra`` YAML goes into its ``sim:`` section when it starts with
        two spaces, else at the top level; ``top`` always at the top level."""
        p = self.tmp / "hil.yaml"
        rto = replies_timeout_s if replies_timeout_s is not None else (2.0 if SLOW else 0.5)
        sim = f"sim:\n  lockstep_idle_advance_s: {idle_advance_s}\n"
        extra_top = top
        top = ""
        if extra.startswith("  "):
            sim += extra
        else:
            top = extra
        p.write_text(
            f"extends: {ROOT / 'configs' / 'vcan.yaml'}\n"
            f"bus: {{channel: {VCAN}}}\n"
            f"timing: {{throttle: false, replies_timeout_s: {rto}}}\n"
            "safety: {approach_speed: 2.0}\n" + sim + top + extra_top
        )
        return p

    def simarm(self, cfg: Path, *extra: str, truth: bool = True) -> Proc:
        argv = [str(BIN / "ndo-simarm"), "--config", str(cfg), "--log-level", "info"]
        if truth:
            argv += ["--ground-truth", str(self.tmp / "truth.csv")]
        p = Proc("simarm", [*argv, *extra], self.tmp / "simarm.log")
        self.procs.append(p)
        self.wait_for(lambda: "simarm_started" in p.text() or not p.alive(), "ndo-simarm to start", T_START)
        assert p.alive(), p.text()
        return p

    def ndod(
        self, cfg: Path, *extra: str, sock: Path | None = None, name: str = "ndod", wait: bool = True
    ) -> Proc:
        argv = [
            str(BIN / "ndod"),
            "--config",
            str(cfg),
            "--socket",
            str(sock or self.sock),
            "--log-level",
            "info",
        ]
        p = Proc(name, [*argv, *extra], self.tmp / f"{name}.log")
        self.procs.append(p)
        if wait:
            self.wait_for(
                lambda: self._answering(sock or self.sock) or not p.alive(), "ndod to answer", T_START
            )
            assert p.alive(), p.text()
        return p

    def _answering(self, sock: Path) -> bool:
        if not sock.exists():
            return False
        try:
            st = self.status(sock)
        except ArmError:
            return False
        return all(j["reply_age_cycles"] is not None for j in st["joints"])

    def ctl(
        self, *args: str, check: bool = True, sock: Path | None = None
    ) -> subprocess.CompletedProcess[str]:
        r = subprocess.run(
            [str(BIN / "ndoctl"), *args, "--socket", str(sock or self.sock)],
            capture_output=True,
            text=True,
            timeout=T_START,
        )
        if check and r.returncode != 0:
            raise AssertionError(f"ndoctl {' '.join(args)} -> {r.returncode}: {r.stdout}{r.stderr}")
        return r

    def stats(self) -> dict:
        """`ndoctl stats --json`'s result, asked again while the answer times out: the loop answers
        between its cycles, and under emulation a FAULT cycle that waits out its replies' timeout can
        keep it past the 2 s bound (as in ``wait_state``)."""
        got: dict = {}

        def answered() -> bool:
            r = self.ctl("stats", "--json", check=False)
            if r.returncode == 0:
                got.update(json.loads(r.stdout)["result"])
                return True
            if '"timeout"' in r.stdout:
                return False
            raise AssertionError(f"ndoctl stats -> {r.returncode}: {r.stdout}{r.stderr}")

        self.wait_for(answered, "ndoctl stats to answer", T_START)
        return got

    def status(self, sock: Path | None = None) -> dict:
        """The daemon's status, through the Python client (one connection per call: daemons come and go)."""
        with Arm(sock or self.sock, timeout=T_START) as arm:
            return arm.status()

    def wait_for(self, cond, what: str, timeout: float) -> None:
        if not until(cond, timeout, POLL_S):
            logs = "\n".join(f"--- {p.name}\n{p.text()[-1500:]}" for p in self.procs)
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}\n{logs}")

    def spy_caught_up(self) -> list[can.Message]:
        """Every frame the bus carried until now, once the spy has them: a sentinel sent from a socket
        of its own reaches the spy after every frame sent before it (one bus, one order). The frames
        before the sentinel (their indices as in ``spy.frames``)."""
        n = len(self.spy.frames)
        self._sentinels += 1
        tag = self._sentinels.to_bytes(4, "little")
        with can.Bus(interface="socketcan", channel=VCAN) as b:
            b.send(can.Message(arbitration_id=SENTINEL_ID, is_extended_id=True, data=tag))

        def seen() -> int | None:
            fr = self.spy.frames
            return next(
                (
                    i
                    for i in range(n, len(fr))
                    if fr[i].arbitration_id == SENTINEL_ID and bytes(fr[i].data) == tag
                ),
                None,
            )

        self.wait_for(lambda: seen() is not None, "the spy's sentinel frame", T_START)
        return list(self.spy.frames[: seen()])

    def wait_state(self, state: str, timeout: float) -> dict:
        last: dict = {}

        def ok() -> bool:
            nonlocal last
            try:
                last = self.status()
            except ArmError as exc:
                # the loop answers status between its cycles: under software emulation, a cycle that
                # waits out its replies' timeout (motors just killed) can keep it past the 2 s snapshot
                # bound; the state asked for must still come within this wait's own timeout
                if exc.code != "timeout":
                    raise
                return False
            return last["state"] == state

        self.wait_for(ok, f"state {state}", timeout)
        return last

    def close(self) -> None:
        for p in reversed(self.procs):
            p.stop()
        if self.notifier is not None:
            self.notifier.stop()
        self.bus.shutdown()
        shutil.rmtree(self.sockdir, ignore_errors=True)


@pytest.fixture
def hil(tmp_path):
    h = Hil(tmp_path)
    yield h
    h.close()
