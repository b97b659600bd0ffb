"""Operating ndod: every ndoctl verb end to end against a running daemon (ndod as a separate process with
the embedded simulated arm), the control socket's defences, the service files, sd_notify."""

from __future__ import annotations

import configparser
import contextlib
import json
import os
import shutil
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ndoarm.config import ConfigError
from ndoarm.daemon import load_config
from ndoarm.ipc import MAX_LINE, Client, IpcError
from ndoarm.ipc.requests import validate

from .conftest import CONFIGS, ROOT
from .support import BIN, Ndod, _config, _raw, run, until


@pytest.fixture(scope="module")
def ndod(tmp_path_factory):
    d = Ndod(tmp_path_factory.mktemp("ndod"))
    yield d
    d.stop()


def test_every_verb_human_and_json(ndod, capsys, tmp_path):
    rc, out, _ = run(capsys, ndod.ctl("status"))
    assert rc == 0 and out.startswith("state IDLE") and "shoulder" in out
    rc, out, _ = run(capsys, ndod.ctl("status", "--json"))
    assert rc == 0 and json.loads(out)["result"]["state"] == "IDLE"
    rc, _, err = run(capsys, ndod.ctl("start"))
    assert rc == 1 and "start needs HOLD" in err and "[bad_state]" in err
    rc, out, _ = run(capsys, ndod.ctl("start", "--json"))
    assert rc == 1 and json.loads(out)["error"]["code"] == "bad_state"

    wave = tmp_path / "wave.yaml"
    wave.write_text(
        "points:\n  - {t: 0, q: [0, -1.2, 0]}\n  - {t: 1, q: [0.2, -1.0, 0.3]}\n  - {t: 2, q: [0, -1.2, 0]}\n"
    )
    rc, out, _ = run(capsys, ndod.ctl("load", str(wave)))
    assert rc == 0 and out.startswith("loaded wave: 2.000 s")
    rc, out, _ = run(capsys, ndod.ctl("load", str(wave), "--name", "wave2", "--json"))
    assert rc == 0 and json.loads(out)["result"]["name"] == "wave2"
    rc, out, _ = run(capsys, ndod.ctl("list"))
    assert rc == 0 and "paper" in out and "wave2" in out
    rc, out, _ = run(capsys, ndod.ctl("list", "--json"))
    assert {t["name"] for t in json.loads(out)["result"]} == {"paper", "wave", "wave2"}

    rc, out, _ = run(capsys, ndod.ctl("enable"))
    assert rc == 0 and out.startswith("state HOLD")
    rec = tmp_path / "rec.csv"
    rc, out, _ = run(capsys, ndod.ctl("record", "start", str(rec)))
    assert rc == 0 and str(rec) in out
    rc, out, _ = run(capsys, ndod.ctl("start", "wave", "--json"))
    assert rc == 0 and json.loads(out)["result"]["trajectory"] == "wave"
    ndod.wait_state("HOLD")  # the approach and the 2 s wave ran to the end
    rc, out, _ = run(capsys, ndod.ctl("start", "paper"))
    assert rc == 0 and "RUNNING" in out
    t0 = ndod.status()["t"]
    ndod.wait_status(lambda st: st["t"] >= t0 + 1.0, "1 s of the run")
    rc, out, _ = run(capsys, ndod.ctl("stop"))
    assert rc == 0 and out.startswith("state STOPPING")
    ndod.wait_state("HOLD")
    rc, out, _ = run(capsys, ndod.ctl("record", "stop"))
    assert rc == 0 and out.startswith("wrote") and "lost" not in out
    rc, _, err = run(capsys, ndod.ctl("record", "stop"))
    assert rc == 1 and "not recording" in err
    rc, out, _ = run(capsys, ["plot", str(rec), "--out", str(tmp_path / "plots")])
    assert rc == 0 and out.count("wrote") == 5
    assert (tmp_path / "plots" / "tracking.png").stat().st_size > 5000

    rc, out, _ = run(capsys, ndod.ctl("stats"))
    assert rc == 0 and "compute" in out and "rejected frames" in out
    assert "friction feed-forward: Coulomb" in out  # as adapted at reversals (docs/controller.md 8k)
    rc, out, _ = run(capsys, ndod.ctl("stats", "--json"))
    s = json.loads(out)["result"]
    assert s["cycles"] > 1000 and s["faults"] == 0
    assert len(s["friction_ff"]["coulomb"]) == 3 and s["friction_ff"]["adaptations"] >= 0

    rc, out, _ = run(capsys, ndod.ctl("estop"))
    assert rc == 0 and out.startswith("state FAULT")
    rc, _, err = run(capsys, ndod.ctl("enable"))
    assert rc == 1 and "enable needs IDLE" in err
    rc, out, _ = run(capsys, ndod.ctl("reset", "--json"))
    assert rc == 0 and json.loads(out)["result"]["state"] == "IDLE"
    rc, out, _ = run(capsys, ndod.ctl("enable"))
    assert rc == 0
    rc, out, _ = run(capsys, ndod.ctl("disable"))
    assert rc == 0 and out.startswith("state IDLE")


def test_input_errors_exit_2(ndod, capsys, tmp_path):
    rc, _, err = run(capsys, ndod.ctl("load", str(tmp_path / "missing.csv")))
    assert rc == 2 and "no such file" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,q1,q2,q3\n0,0,-1.2,0\n1,inf,-1.2,0\n")
    rc, _, err = run(capsys, ndod.ctl("load", str(bad)))
    assert rc == 2 and "row 2: q joint 1 is not finite" in err
    rc, out, _ = run(capsys, ndod.ctl("load", str(bad), "--json"))
    assert rc == 2 and json.loads(out)["error"]["code"] == "invalid_trajectory"
    rc, _, err = run(capsys, ndod.ctl("start", "nosuch"))
    assert rc == 2 and "no trajectory named 'nosuch'" in err
    rc, _, err = run(capsys, ["plot", str(bad)])
    assert rc == 2 and "not an ndod telemetry recording" in err
    assert ndod.status()["state"] == "IDLE"


def test_console_script_and_dead_daemon(tmp_path):
    out = subprocess.run(
        [str(BIN / "ndoctl"), "status", "--socket", str(tmp_path / "none.sock")],
        capture_output=True,
        text=True,
    )
    assert out.returncode == 3 and "no daemon socket" in out.stderr
    out = subprocess.run([str(BIN / "ndoctl"), "frobnicate"], capture_output=True, text=True)
    assert out.returncode == 2


def test_socket_is_0660_and_a_second_daemon_is_refused(ndod, tmp_path):
    assert (os.stat(ndod.sock).st_mode & 0o777) == 0o660
    log = tmp_path / "second.log"
    p = subprocess.run(
        [str(BIN / "ndod"), "--config", str(ndod.cfg), "--socket", str(ndod.sock)],
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
        timeout=30,
    )
    assert p.returncode == 4 and "another ndod is answering" in log.read_text()
    assert ndod.status()["state"] in ("IDLE", "HOLD")


@pytest.mark.skipif(os.getuid() != 0, reason="needs root to drop to another uid")
def test_a_client_with_foreign_credentials_is_refused():
    """The real SO_PEERCRED path: a server on a world-reachable socket (mode opened up to 0666 so that
    only the peer check decides), a forked client that drops to uid/gid 65534."""
    import tempfile

    from ndoarm.daemon.server import Server
    from ndoarm.logs import setup as setup_logs

    calls: list[str] = []
    base = Path(tempfile.mkdtemp(prefix="ndoipc-", dir="/tmp"))
    os.chmod(base, 0o755)
    srv = Server(
        base / "s.sock",
        lambda cmd, args, _: calls.append(cmd) or {"ok": 1},
        log=setup_logs("error", json=True),
    )
    srv.start()
    try:
        assert (os.stat(base / "s.sock").st_mode & 0o777) == 0o660
        os.chmod(base / "s.sock", 0o666)
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # child: become nobody and ask
            os.close(r)
            try:
                os.setgid(65534)
                os.setuid(65534)
                s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                s.settimeout(5)
                s.connect(str(base / "s.sock"))
                with contextlib.suppress(BrokenPipeError):  # it may refuse before we finish speaking
                    s.sendall(b'{"cmd": "estop"}\n')
                os.write(w, s.recv(4096))
            except Exception as exc:
                os.write(w, repr(exc).encode())
            finally:
                os._exit(0)
        os.close(w)
        os.waitpid(pid, 0)
        raw = os.read(r, 4096).decode()
        os.close(r)
        with Client(base / "s.sock") as c:  # root is allowed
            assert c.call("status") == {"ok": 1}
    finally:
        srv.stop()
        shutil.rmtree(base, ignore_errors=True)
    reply = json.loads(raw)
    assert reply["ok"] is False and reply["error"]["code"] == "permission_denied", raw
    assert calls == ["status"] and srv.counters["refused"] == 1


def _is_valid(obj) -> bool:
    try:
        validate(obj)
        return True
    except IpcError:
        return False


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
    max_leaves=12,
)
requests = st.one_of(
    json_values,
    st.fixed_dictionaries(
        {"cmd": st.sampled_from(["start", "load", "record", "enable", "status", "nope"])},
        optional={"args": json_values, "id": json_values, "x": json_values},
    ),
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(req=requests)
def test_fuzzed_requests_get_clear_errors_and_change_nothing(ndod, req):
    if _is_valid(req):
        return  # a valid request is not fuzz
    before = ndod.status()["state"]
    replies = _raw(ndod.sock, (json.dumps(req) + "\n").encode())
    assert len(replies) == 1 and replies[0]["ok"] is False
    assert replies[0]["error"]["code"] and replies[0]["error"]["message"]
    assert ndod.status()["state"] == before


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=300))
def test_fuzzed_bytes(ndod, data):
    before = ndod.status()["state"]
    replies = _raw(ndod.sock, data.replace(b"\n", b" ") + b"\n", timeout=2.0)
    assert all(r["ok"] is False for r in replies)
    assert ndod.status()["state"] == before


def test_huge_and_truncated_lines_and_many_clients(ndod):
    before = ndod.status()["state"]
    r = _raw(ndod.sock, b'{"cmd": "' + b"x" * (MAX_LINE + 10) + b'"}\n')
    assert r and r[-1]["error"]["code"] == "too_long"
    r = _raw(ndod.sock, b'{"cmd": "sta', timeout=1.0)  # truncated, connection closed: no answer, no harm
    assert r == []
    r = _raw(ndod.sock, b'{"cmd": "status"}\n{"cmd": 5}\n[1,2\n')
    assert [x["ok"] for x in r] == [True, False, False]
    results: list[bool] = []
    errors: list[str] = []

    def client() -> None:
        try:
            with Client(ndod.sock) as c:
                for _ in range(20):
                    results.append(c.call("status")["state"] == before)
        except IpcError as exc:
            errors.append(f"{exc.code}: {exc.message}")

    # 8 at once: below the server's MAX_CLIENTS even while connections of the tests above still close
    threads = [threading.Thread(target=client) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert errors == [] and len(results) == 160 and all(results)


def test_more_clients_than_allowed_are_refused_cleanly(ndod):
    """Beyond MAX_CLIENTS idle connections, the longest idle give way, each told why
    (tests/test_sockets.py has the rest: every slot busy, then only estop gets through)."""
    import select

    from ndoarm.ipc import MAX_CLIENTS

    before = ndod.status()["state"]
    held = []
    try:
        for _ in range(MAX_CLIENTS + 4):
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            s.settimeout(5)
            s.connect(str(ndod.sock))
            held.append(s)
        t_end = time.monotonic() + 20
        while len(select.select(held, [], [], 0.05)[0]) < 4 and time.monotonic() < t_end:
            pass
        told = 0
        for s in select.select(held, [], [], 0)[0]:
            data = s.recv(4096)
            if data and json.loads(data.splitlines()[0])["error"]["code"] == "idle_closed":
                told += 1
        assert told >= 4
    finally:
        for s in held:
            s.close()
    assert ndod.status()["state"] == before


def test_sd_notify_ready_and_watchdog(tmp_path):
    addr = str(tmp_path / "notify.sock")
    rx = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    rx.bind(addr)
    rx.settimeout(20)
    d = Ndod(tmp_path, env={"NOTIFY_SOCKET": addr, "WATCHDOG_USEC": "200000"})
    got: list[str] = []
    try:
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end and sum(m == "WATCHDOG=1" for m in got) < 5:
            got.append(rx.recv(4096).decode())
    finally:
        rc = d.stop()
        rx.close()
    assert any(m.startswith("READY=1") for m in got), got
    assert sum(m == "WATCHDOG=1" for m in got) >= 5
    assert got.index(next(m for m in got if m.startswith("READY=1"))) < got.index("WATCHDOG=1")
    assert rc == 0


def test_sdnotify_unit():
    from ndoarm.daemon.sdnotify import Notifier

    n = Notifier({"WATCHDOG_USEC": "2000000"})
    assert not n.enabled and n.watchdog_interval_s == 1.0 and n.ready() is False
    assert Notifier({"WATCHDOG_USEC": "100", "WATCHDOG_PID": "1"}).watchdog_interval_s is None


def test_unit_files_pass_systemd_analyze_verify(tmp_path):
    tool = shutil.which("systemd-analyze")
    assert tool, "systemd-analyze (Debian's systemd package) is needed to verify the unit files"
    unit = (ROOT / "systemd" / "ndod@.service").read_text()
    assert "ExecStart=/usr/local/bin/ndod " in unit
    (tmp_path / "ndod@.service").write_text(unit.replace("/usr/local/bin/ndod", str(BIN / "ndod")))
    p = subprocess.run([tool, "verify", str(tmp_path / "ndod@can0.service")], capture_output=True, text=True)
    assert p.returncode == 0 and p.stderr.strip() == "" and p.stdout.strip() == "", p.stderr
    keys = ("Type=notify", "WatchdogSec=", "Restart=on-failure", "CPUSchedulingPolicy=fifo")
    keys += ("LimitRTPRIO=", "LimitMEMLOCK=", "TimerSlackNSec=", "RuntimeDirectory=")
    for key in keys:
        assert key in unit
    net = configparser.ConfigParser()
    net.optionxform = str
    net.read(ROOT / "systemd" / "80-can0.network")
    assert net["Match"]["Name"] == "can0" and net["CAN"]["BitRate"] == "1M" and net["CAN"]["RestartSec"]


@pytest.mark.parametrize(
    ("yaml_text", "message"),
    [
        ("arm: {link_masses: [1, 1]}", r"arm\.link_masses: expected 3 numbers"),
        (
            "controller: {observer: {gain: -1}}",
            r"controller\.observer\.gain: expected a number > 0 <= 10000, got -1",
        ),
        ("controller: {name: pid}", r"controller\.name: expected one of ndo-bgftsmc"),
        ("joints: [{motor: ak80-9, can_id: 1}]", r"joints: expected a list of 3 joints"),
        ("bus: {bitrate: 500000}", r"bus\.bitrate: 6 frames .* 500 kbit/s"),
        ("bus: {interface: 3}", r"bus\.interface: expected a python-can interface name, got 3"),
        ("timing: {pacing: soon}", r"timing\.pacing: expected one of clock, replies, got 'soon'"),
        (
            "timing: {rt: {cpu_affinity: [-1]}}",
            r"timing\.rt\.cpu_affinity\[0\]: expected an integer 0\.\.1023, got -1",
        ),
        (
            "safety: {torque_limit: 99}",
            r"safety\.torque_limit\[0\]: 99 N m exceeds the motor's peak torque 18 N m",
        ),
        (
            "safety: {position_limits: [[1, 0], [0, 1], [0, 1]]}",
            r"safety\.position_limits\[0\]: expected min < max",
        ),
        ("sim: {embedded: yes-please}", r"sim\.embedded: expected true or false"),
        ("sim: {embedded: true, pace: warp}", r"sim\.pace: expected one of realtime, lockstep"),
        ("telemetry: {ring_size: 5}", r"telemetry\.ring_size: expected an integer 1000..4194304, got 5"),
        ("trajectories: {paper_duration_s: 0}", r"trajectories\.paper_duration_s: expected a number >= 0.1"),
        ("model_error: {hbar: 0}", r"model_error\.hbar: expected a number >= 0.1 <= 2, got 0"),
    ],
)
def test_config_errors_name_the_key_path_value_and_expectation(tmp_path, yaml_text, message):
    p = tmp_path / "c.yaml"
    p.write_text(f"extends: {CONFIGS / 'platform.yaml'}\n{yaml_text}\n")
    with pytest.raises(ConfigError, match=message):
        load_config(p)


def test_ipc_config_errors(tmp_path):
    from ndoarm.ipc.settings import ipc_settings

    p = tmp_path / "c.yaml"
    p.write_text("ipc: {socket: 5}\n")
    with pytest.raises(ConfigError, match=r"ipc\.socket: expected a path, got 5"):
        ipc_settings(p, "can0")
    p.write_text("ipc: {sockets: /x}\n")
    with pytest.raises(ConfigError, match=r"ipc\.sockets: unknown key"):
        ipc_settings(p, "can0")


@pytest.mark.skipif(os.getuid() != 0, reason="the unit's /run/ndod needs root")
def test_ndoctl_finds_ndod_started_as_the_unit_starts_it(tmp_path, capsys, monkeypatch):
    """systemd sets RUNTIME_DIRECTORY=/run/ndod for ndod; an operator's ndoctl has no such variable."""
    monkeypatch.delenv("RUNTIME_DIRECTORY", raising=False)
    monkeypatch.delenv("NDOD_SOCKET", raising=False)
    chan = f"unit{os.getpid()}"
    rd = Path("/run/ndod")
    made = not rd.exists()
    rd.mkdir(mode=0o750, exist_ok=True)
    cfg = _config(tmp_path)
    log = (tmp_path / "ndod.log").open("w")
    env = {**os.environ, "RUNTIME_DIRECTORY": str(rd)}
    p = subprocess.Popen(
        [str(BIN / "ndod"), "--config", str(cfg), "--bus", chan],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
    )
    try:
        until(lambda: (rd / f"{chan}.sock").exists() or p.poll() is not None, 30, 0.05)
        rc, out, err = run(capsys, ["status", "--config", str(cfg), "--bus", chan])
        assert rc == 0 and out.startswith("state IDLE"), (
            out + err + (tmp_path / "ndod.log").read_text()[-1500:]
        )
    finally:
        p.terminate()
        p.wait(10)
        if made:
            shutil.rmtree(rd, ignore_errors=True)
