"""Fault injection against ndod as a process (issue 10, items 3-8): signals, who may speak for the daemon,
e-stop under load, no client-named paths, bounded work, clock pacing with the embedded arm. Timing is
never asserted here (bench/bench_isolation.py prints it)."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from ndoarm.ipc import MAX_CLIENTS, Client, IpcError, check_dir
from ndoarm.ipc.requests import SCHEMA

from .support import BIN, Ndod, _config, _raw, run, wait_until

ROOT_ONLY = pytest.mark.skipif(os.getuid() != 0, reason="needs root to act as another uid")


@pytest.fixture(scope="module")
def ndod(tmp_path_factory):
    d = Ndod(tmp_path_factory.mktemp("ndodf"))
    yield d
    d.stop()


def _ndod_rc(tmp: Path, sock: Path, timeout: float = 30) -> tuple[int, str]:
    log = tmp / "ndod.log"
    p = subprocess.run(
        [str(BIN / "ndod"), "--config", str(_config(tmp)), "--socket", str(sock)],
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        timeout=timeout,
    )
    return p.returncode, log.read_text()


# --- item 3: SIGHUP ----------------------------------------------------------------------------------


def test_sighup_while_running_ends_cleanly_with_zero_then_exit(tmp_path, capsys):
    d = Ndod(tmp_path)
    try:
        assert run(capsys, d.ctl("enable"))[0] == 0
        assert run(capsys, d.ctl("start", "paper"))[0] == 0
        t0 = d.status()["t"]
        d.wait_status(lambda st: st["t"] >= t0 + 0.5, "0.5 s into the run")
        d.proc.send_signal(signal.SIGHUP)
        rc = d.proc.wait(10)
    finally:
        d.stop()
    log = (tmp_path / "ndod.log").read_text()
    events = [json.loads(x) for x in log.splitlines() if x.startswith("{")]
    names = [e["event"] for e in events]
    assert rc == 0, log[-2000:]
    assert {"event": "signal", "signal": "SIGHUP"}.items() <= next(
        e for e in events if e["event"] == "signal"
    ).items()
    assert "final_frames" in names and names.index("final_frames") < names.index("loop_stopped")
    assert not d.sock.exists()  # the service process is gone with it


# --- item 4: the socket's directory and the server's identity ---------------------------------------------


def test_a_precreated_world_writable_socket_directory_is_refused(tmp_path):
    bad = Path(tempfile.mkdtemp(prefix="ndod-precreated-"))
    try:
        os.chmod(bad, 0o777)
        rc, log = _ndod_rc(tmp_path, bad / "ndod.sock")
        assert rc == 4 and "lets others write to it" in log, log[-1500:]
        with pytest.raises(IpcError, match="lets others write"):
            Client(bad / "ndod.sock").connect()
    finally:
        shutil.rmtree(bad)


@ROOT_ONLY
def test_a_socket_directory_owned_by_another_user_or_a_symlink_is_refused(tmp_path):
    other = Path(tempfile.mkdtemp(prefix="ndod-foreign-"))
    link = Path(tempfile.mkdtemp(prefix="ndod-link-")) / "sockdir"
    try:
        os.chown(other, 65534, 65534)
        rc, log = _ndod_rc(tmp_path, other / "ndod.sock")
        assert rc == 4 and "owned by uid 65534" in log, log[-1500:]
        link.symlink_to(tmp_path)
        with pytest.raises(IpcError, match="not a directory"):
            check_dir(link, {0})
    finally:
        shutil.rmtree(other)
        shutil.rmtree(link.parent)


FAKE = """
import os, socket, sys
s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
s.bind(sys.argv[1]); os.chmod(sys.argv[1], 0o666)
os.setgid(65534); os.setuid(65534)
s.listen(4)  # SO_PEERCRED reports who called listen()
print("ready", flush=True)
while True:
    c, _ = s.accept()
    c.recv(4096)
    c.sendall(b'{"ok": true, "id": 1, "result": {"state": "FAULT"}}\\n')
    c.close()
"""


@ROOT_ONLY
def test_a_fake_server_is_not_believed(tmp_path, capsys):
    base = Path(tempfile.mkdtemp(prefix="ndod-fake-"))
    os.chmod(base, 0o755)
    fake = subprocess.Popen([sys.executable, "-c", FAKE, str(base / "ndod.sock")], stdout=subprocess.PIPE)
    try:
        assert fake.stdout is not None and fake.stdout.readline().strip() == b"ready"
        rc, out, err = run(capsys, ["estop", "--socket", str(base / "ndod.sock")])
        assert rc == 4 and "answered by uid 65534" in err and "not believed" in err, (out, err)
        assert "FAULT" not in out
    finally:
        fake.kill()
        fake.wait()
        shutil.rmtree(base)


# --- item 5: the e-stop always gets through, and no request pattern slows the loop ------------------------


def _taken(c: Client) -> int:
    """The connections the server has taken: admitted, or put in the overflow queue (or refused busy)."""
    ipc = c.call("stats")["ipc"]
    return ipc["accepted"] + ipc["overflow"]


def _hold(sock: Path, n: int) -> list[socket.socket]:
    held = []
    for _ in range(n):
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(str(sock))  # blocking: waits for the listen backlog rather than failing with EAGAIN
        held.append(s)
    return held


@pytest.mark.parametrize("idle", [50, MAX_CLIENTS + 40])
def test_estop_gets_through_with_idle_clients_connected(tmp_path, capsys, idle):
    d = Ndod(tmp_path)
    held: list[socket.socket] = []
    try:
        assert run(capsys, d.ctl("enable"))[0] == 0
        with Client(d.sock) as watch:  # one busy slot: the server's count of the connections it took
            taken = _taken(watch)
            held = _hold(d.sock, idle)
            wait_until(lambda: _taken(watch) >= taken + idle, f"the server taking {idle}", 60, 0.02)
            t0 = time.monotonic()
            rc, out, err = run(capsys, d.ctl("estop"))
            dt = time.monotonic() - t0
        print(f"estop with {idle} idle clients: {dt * 1e3:.1f} ms")
        assert rc == 0 and out.startswith("state FAULT"), (out, err)
    finally:
        for s in held:
            s.close()
        d.stop()


def test_a_status_flood_does_not_lock_out_estop_nor_stop_the_loop(ndod, capsys):
    stop = threading.Event()
    answered = [0]

    def flood() -> None:
        with Client(ndod.sock) as c:
            while not stop.is_set():
                c.call("status")
                answered[0] += 1

    threads = [threading.Thread(target=flood, daemon=True) for _ in range(4)]
    k0 = ndod.status()["k"]
    for t in threads:
        t.start()
    try:
        # the flood answered, and the loop ran on under it (its rate: bench/bench_isolation.py)
        st = ndod.wait_status(lambda st: answered[0] > 50 and st["k"] > k0 + 500, "50 answers, 500 cycles")
        assert run(capsys, ndod.ctl("enable"))[0] == 0
        rc, out, _ = run(capsys, ndod.ctl("estop"))
        assert rc == 0 and out.startswith("state FAULT")
        k1 = ndod.status()["k"]
    finally:
        stop.set()
        for t in threads:
            t.join(5)
    assert k1 > st["k"]  # and on, through the enable and the e-stop
    assert run(capsys, ndod.ctl("reset"))[0] == 0


# --- item 6: the daemon opens no path a client names -------------------------------------------------------


def test_no_request_names_a_path(ndod):
    assert all(arg not in ("path", "file") for args in SCHEMA.values() for arg in args)
    r = _raw(ndod.sock, b'{"cmd": "load", "args": {"path": "/etc/shadow", "name": "x"}}\n')
    assert r[0]["error"]["code"] == "bad_argument" and "unknown argument 'path'" in r[0]["error"]["message"]
    r = _raw(ndod.sock, b'{"cmd": "record_start", "args": {"path": "/root/x.csv"}}\n')
    assert r[0]["error"]["code"] == "unknown_command"


def test_ndoctl_reads_the_file_itself_and_refuses_a_fifo(ndod, capsys, tmp_path):
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    rc, _, err = run(capsys, ndod.ctl("load", str(fifo)))
    assert rc == 2 and "not a regular file" in err
    secret = tmp_path / "secret.csv"
    secret.write_text("root:x:0:0\n")
    rc, _, err = run(capsys, ndod.ctl("load", str(secret)))
    assert rc == 2 and "header" in err  # the user's own file, read by the user: no daemon privilege used


def test_a_recording_is_written_by_the_client(ndod, capsys, tmp_path):
    rec = tmp_path / "rec.csv"
    rc, out, _ = run(capsys, ndod.ctl("record", "run", str(rec), "--duration", "0.5"))
    assert rc == 0 and out.splitlines() == [
        "recording",
        f"wrote {len(rec.read_text().splitlines()) - 1} rows to {rec}",
    ], out
    lines = rec.read_text().splitlines()
    assert lines[0].startswith("k,t,state") and len(lines) > 100
    assert os.stat(rec).st_uid == os.getuid()
    rc, _, err = run(capsys, ndod.ctl("record", "stop", str(rec)))
    assert rc == 2 and "takes no FILE" in err


# --- item 7: bounded work -----------------------------------------------------------------------------


def test_a_trajectory_of_1e9_seconds_is_refused_by_name_not_by_memory(ndod, capsys, tmp_path):
    huge = tmp_path / "huge.csv"
    huge.write_text("t,q1,q2,q3\n0,0,-1.2,0\n1e9,0,-1.2,0\n")
    rc, _, err = run(capsys, ndod.ctl("load", str(huge)))
    assert rc == 2 and "lasts 1e+09 s, at most 600 s" in err and "Memory" not in err, err


def test_stored_trajectories_are_bounded(ndod, capsys, tmp_path):
    from ndoarm.daemon.plans import MAX_PLANS

    wave = tmp_path / "w.csv"
    wave.write_text("t,q1,q2,q3\n0,0,-1.2,0\n1,0.1,-1.1,0\n2,0,-1.2,0\n")
    have = len(ndod.status() and Client(ndod.sock).connect().call("list"))
    for i in range(MAX_PLANS - have):
        assert run(capsys, ndod.ctl("load", str(wave), "--name", f"w{i}"))[0] == 0
    rc, _, err = run(capsys, ndod.ctl("load", str(wave), "--name", "one_too_many"))
    assert rc == 2 and f"at most {MAX_PLANS}" in err
    for i in range(MAX_PLANS - have):
        assert run(capsys, ndod.ctl("unload", f"w{i}"))[0] == 0


def test_a_240_s_trajectory_loads_while_the_arm_runs(tmp_path, capsys):
    d = Ndod(tmp_path)
    try:
        long = tmp_path / "long.csv"
        ts = [k / 10 for k in range(2401)]
        rows = ["t,q1,q2,q3"] + [
            f"{t:.1f},{0.2 * math.sin(0.5 * t):.6f},{-1.2 + 0.1 * math.sin(0.3 * t):.6f},0" for t in ts
        ]
        long.write_text("\n".join(rows) + "\n")
        assert run(capsys, d.ctl("enable"))[0] == 0
        assert run(capsys, d.ctl("start", "paper"))[0] == 0
        rc, out, err = run(capsys, d.ctl("load", str(long)))
        assert rc == 0 and "240.000 s" in out, err
        st = d.status()
        assert st["state"] == "RUNNING" and not st["fault"]
        d.wait_state("HOLD")
        rc, out, _ = run(capsys, d.ctl("start", "long"))
        assert rc == 0 and "RUNNING" in out  # a 240 s plan reaches the loop and runs
        t0 = d.status()["t"]
        st = d.wait_status(lambda st: st["state"] != "RUNNING" or st["t"] >= t0 + 1.0, "1 s of the run")
        assert st["state"] == "RUNNING", st
    finally:
        d.stop()


# --- item 8: clock pacing with the embedded arm ------------------------------------------------------------


def test_clock_pacing_with_the_embedded_arm_runs_the_paper_trajectory_without_a_fault(tmp_path, capsys):
    d = Ndod(tmp_path, pacing="clock")
    try:
        assert run(capsys, d.ctl("enable"))[0] == 0
        assert run(capsys, d.ctl("start", "paper"))[0] == 0
        # polled as slowly as before: each status costs the clock-paced loop a round trip
        st = d.wait_status(lambda st: st["state"] != "RUNNING", "the end of the run", 60, poll=0.2)
        assert st["state"] == "HOLD" and not st["fault"], st
        stats = Client(d.sock).connect().call("stats")
        assert stats["pacing"] == "clock" and stats["faults"] == 0
    finally:
        d.stop()


def test_load_does_not_replace_a_name_without_replace_and_unload_removes_one(ndod, capsys, tmp_path):
    wave = tmp_path / "paper.csv"  # the built-in name
    wave.write_text("t,q1,q2,q3\n0,0,-1.2,0\n1,0.1,-1.1,0\n2,0,-1.2,0\n")
    rc, _, err = run(capsys, ndod.ctl("load", str(wave)))
    assert rc == 2 and "'paper' is already loaded" in err and "--replace" in err
    rc, out, _ = run(capsys, ndod.ctl("load", str(wave), "--name", "mine"))
    assert rc == 0
    rc, _, err = run(capsys, ndod.ctl("load", str(wave), "--name", "mine"))
    assert rc == 2 and "already loaded" in err
    rc, out, _ = run(capsys, ndod.ctl("load", str(wave), "--name", "mine", "--replace"))
    assert rc == 0 and out.startswith("loaded mine")
    rc, out, _ = run(capsys, ndod.ctl("unload", "mine"))
    assert rc == 0 and "unloaded mine" in out
    rc, _, err = run(capsys, ndod.ctl("unload", "mine"))
    assert rc == 2 and "no trajectory named 'mine'" in err
    rc, out, _ = run(capsys, ndod.ctl("list", "--json"))
    assert "mine" not in {t["name"] for t in json.loads(out)["result"]}
