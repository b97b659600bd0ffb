"""The control socket under hostile or careless clients (issue 23, findings 5 and 6): idle connections give
way to a new one, a record stream whose reader stalls is dropped, the setpoint rate is decided from the
parsed command, each connection has its own setpoint step check, and the trajectory bounds are checked
before anything is sent while a file at the bounds loads.

Unit tests run the real ``Server`` in this process with a small handler; the rest run ndod as a process.
Every wait is for an event (a line, a counter, a closed stream) with a generous deadline."""

from __future__ import annotations

import contextlib
import json
import select
import shutil
import socket
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from ndoarm.cli import main as ndoctl
from ndoarm.client import Arm, ArmError
from ndoarm.ipc import MAX_CLIENTS, Client, IpcError
from ndoarm.logs import setup as setup_logs

from .conftest import CONFIGS
from .support import Ndod, until

LOG = setup_logs("error", json=True)


def _until(cond: Callable[[], bool], timeout: float = 20.0) -> bool:
    return until(cond, timeout, 0.01)


@contextlib.contextmanager
def served(handler: Callable[..., Any]) -> Iterator[Any]:
    from ndoarm.daemon.server import Server

    base = Path(tempfile.mkdtemp(prefix="ndosock-", dir="/tmp"))
    srv = Server(base / "s.sock", handler, log=LOG)
    srv.start()
    try:
        yield srv
    finally:
        srv.stop()
        shutil.rmtree(base, ignore_errors=True)


def _connect(path: Path) -> socket.socket:
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(20)
    s.connect(str(path))
    return s


def _line(s: socket.socket) -> dict[str, Any] | None:
    """The first line the server sends on ``s`` (None if it closes first)."""
    buf = b""
    while b"\n" not in buf:
        try:
            chunk = s.recv(4096)
        except OSError:
            return None
        if not chunk:
            return None
        buf += chunk
    return json.loads(buf.split(b"\n", 1)[0])


def _status_handler(cmd: str, args: dict[str, Any], *_: Any) -> Any:
    return {"state": "IDLE", "cmd": cmd}


# -- finding 5: slots, streams, rates, setpoints ----------------------------------------------------------


def test_idle_connections_give_way_to_a_new_one():
    with served(_status_handler) as srv:
        held = [_connect(srv.path) for _ in range(MAX_CLIENTS + 4)]
        try:
            seen = lambda: srv.counters["accepted"] + srv.counters["overflow"] >= len(held)  # noqa: E731
            assert _until(seen)
            with Client(srv.path) as c:  # a client that speaks gets a slot: the longest-idle one gives way
                assert c.call("status")["state"] == "IDLE"
            first = _line(held[0])  # the first connection was the longest idle: told why, then closed
            assert first is not None and first["error"]["code"] == "idle_closed", first
            assert "longest idle" in first["error"]["message"]
            assert held[0].recv(10) == b""
            assert srv.counters["evicted"] == 5
        finally:
            for s in held:
                s.close()


def test_a_client_that_gave_way_connects_again_on_its_next_call():
    with served(_status_handler) as srv, Client(srv.path) as c:
        assert c.call("status")["state"] == "IDLE"
        # the server ends c's request after the reply it read: until then c is busy, and cannot give way
        assert _until(lambda: not any(x.busy for x in srv.slots.live))
        held = [_connect(srv.path) for _ in range(MAX_CLIENTS)]  # c, the longest idle, gives way
        try:
            assert _until(lambda: srv.counters["evicted"] == 1)
            assert c.call("status")["state"] == "IDLE"  # told idle_closed: opened again, asked again
            assert srv.counters["evicted"] == 2  # and the longest idle of the others gave way for it
        finally:
            for s in held:
                s.close()


def test_when_every_slot_is_busy_only_estop_gets_through():
    release = threading.Event()
    calls: list[str] = []

    def handler(cmd: str, args: dict[str, Any], *_: Any) -> Any:
        calls.append(cmd)
        if cmd == "enable":
            release.wait(30)
        return {"state": "HOLD"}

    with served(handler) as srv:
        held = [_connect(srv.path) for _ in range(MAX_CLIENTS)]
        try:
            for s in held:
                s.sendall(b'{"cmd": "enable"}\n')
            assert _until(lambda: calls.count("enable") == MAX_CLIENTS)  # every slot busy, none idle
            with pytest.raises(IpcError) as e, Client(srv.path) as c:
                c.call("status")
            assert e.value.code == "busy"
            with Client(srv.path) as c:
                assert c.call("estop") == {"state": "HOLD"}
            assert srv.counters["evicted"] == 0
        finally:
            release.set()
            for s in held:
                s.close()


def test_a_stalled_record_reader_is_dropped(monkeypatch):
    import ndoarm.daemon.server as server_mod

    monkeypatch.setattr(server_mod, "SEND_TIMEOUT_S", 0.3, raising=False)
    ended = threading.Event()

    def handler(cmd: str, args: dict[str, Any], *_: Any) -> Any:
        def rows() -> Iterator[dict[str, Any]]:
            try:
                yield {"columns": ["k"]}
                while True:
                    yield {"n": 1, "rows_b64": "A" * 65536, "lost": 0}
            finally:
                ended.set()

        return rows() if cmd == "record" else {"state": "IDLE"}

    with served(handler) as srv:
        s = _connect(srv.path)
        try:
            s.sendall(b'{"cmd": "record"}\n')
            assert _line(s) is not None  # the stream began; then this reader never reads again
            assert ended.wait(20), "a record stream whose reader stalls must be dropped"
            assert srv.counters["stalled"] == 1
        finally:
            s.close()


def test_setpoint_rate_is_decided_from_the_parsed_command():
    """A frozen clock: nothing refills, so the count of paced requests says what each one cost. A status
    request costs a whole request even with the text "setpoint" in it; a setpoint costs one loop period's
    share (one per ms sustained: RATE_BURST / SETPOINT_COST setpoints before pacing)."""
    from ndoarm.daemon.server import RATE_BURST, SETPOINT_COST

    with served(_status_handler) as srv:
        srv.clock = lambda: 0.0

        def pipeline(line: bytes, n: int) -> None:
            s = _connect(srv.path)
            try:
                s.sendall(line * n)
                got = b""
                while got.count(b"\n") < n:
                    chunk = s.recv(65536)
                    assert chunk
                    got += chunk
            finally:
                s.close()

        pipeline(b'{"cmd": "status", "id": "setpoint"}\n', 60)
        assert srv.counters["paced"] == 60 - int(RATE_BURST)
        free = int(RATE_BURST / SETPOINT_COST)
        assert free == 250  # 1000 setpoints/s sustained: one per loop period at 1 kHz
        srv.counters["paced"] = 0
        pipeline(b'{"cmd": "setpoint", "args": {"q": [0, 0, 0]}}\n', free + 20)
        assert srv.counters["paced"] == 20


def test_a_paced_flood_gets_the_sustained_rate_not_twice_it():
    """The time a paced request waits is credited once: 1000 setpoints past the burst take 1 s (the
    wait counted again at the next request let a flood through at twice the rate: 3194 accepted/s from
    two clients in bench/bench_flood.py, where 2000 was meant)."""
    from ndoarm.daemon.server import RATE_BURST, RATE_PER_S, SETPOINT_COST
    from ndoarm.daemon.slots import Pacer

    now = [0.0]
    p = Pacer(RATE_PER_S, RATE_BURST, lambda: now[0])
    assert sum(p.charge(SETPOINT_COST) for _ in range(250)) == 0.0  # the burst
    for _ in range(1000):
        now[0] += p.charge(SETPOINT_COST)  # the caller sleeps that long
    assert now[0] == pytest.approx(1000 * SETPOINT_COST / RATE_PER_S)


class _FakeLink:
    """The loop's side of a streaming run, as far as the service's setpoint check sees it."""

    def __init__(self, q0: list[float]) -> None:
        self.q0 = q0
        self.sent: list[dict[str, Any]] = []
        self.sp_coalesced = 0

    def call(self, kind: str, args: Any = None, timeout: float = 2.0) -> Any:
        assert kind == "stream_begin"
        return {"state": "STREAMING", "from_q": list(self.q0)}

    def snapshot(self, kind: str, max_age: float | None = None) -> Any:
        return {"state": "STREAMING"}

    def send_setpoint(self, sp: dict[str, Any]) -> None:
        self.sent.append(sp)


def test_two_clients_setpoint_step_checks_are_independent():
    """Client A climbs, client B descends, 0.04 rad a step each (max_step 0.05): each is checked from its
    own last accepted setpoint (its first one from the newest target of the stream)."""
    from ndoarm.daemon import load_config
    from ndoarm.daemon.service import Handler

    cfg = load_config(CONFIGS / "sim.yaml")
    assert cfg.streaming.max_step == pytest.approx(0.05)
    q0 = [0.0, -1.0, 0.0]
    link = _FakeLink(q0)
    handler = Handler(None, link, None, 1, cfg)  # type: ignore[arg-type]
    with served(handler) as srv, Client(srv.path) as a, Client(srv.path) as b:
        a.call("stream_begin")
        a.call("setpoint", q=[0.04, -1.0, 0.0])
        b.call("setpoint", q=[0.0, -1.0, 0.0])  # B's first: from the newest target, 0.04 away
        a.call("setpoint", q=[0.08, -1.0, 0.0])  # from A's own 0.04 (0.08 from B's 0.0)
        b.call("setpoint", q=[-0.04, -1.0, 0.0])  # from B's own 0.0 (0.12 from A's 0.08)
        with pytest.raises(IpcError, match="from the previous one"):
            a.call("setpoint", q=[0.2, -1.0, 0.0])  # still checked: 0.12 from A's own 0.08
        assert [sp["q"][0] for sp in link.sent] == [0.04, 0.0, 0.08, -0.04]


# -- finding 6: the trajectory bounds ---------------------------------------------------------------------


def test_client_refuses_beyond_the_bounds_before_sending(tmp_path):
    from ndoarm.daemon.plans import MAX_DURATION_S, MAX_WAYPOINTS

    arm = Arm(tmp_path / "none.sock")  # no daemon: a refusal before sending is not "no_daemon"
    n = MAX_WAYPOINTS + 1
    with pytest.raises(ArmError) as e:
        arm.load("big", [k * 1e-3 for k in range(n)], [[0.0, 0.0, 0.0]] * n)
    assert e.value.code == "limit" and f"at most {MAX_WAYPOINTS}" in e.value.message
    with pytest.raises(ArmError) as e:
        arm.load("long", [0.0, MAX_DURATION_S + 1.0], [[0.0, 0.0, 0.0]] * 2)
    assert e.value.code == "limit" and f"at most {MAX_DURATION_S:g} s" in e.value.message


def _csv(path: Path, n: int) -> Path:
    """A full-precision CSV, as a planner writes it: bench/bench_load.py's writer (one copy)."""
    import importlib.util
    import sys

    bench = str(Path(__file__).parents[1] / "bench")
    if bench not in sys.path:
        sys.path.insert(0, bench)  # bench_load imports its neighbour ndod_proc
    spec = importlib.util.spec_from_file_location(
        "bench_load", Path(__file__).parents[1] / "bench" / "bench_load.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.csv(path, n)


def test_ndoctl_refuses_beyond_max_waypoints_before_sending(tmp_path, capsys):
    from ndoarm.daemon.plans import MAX_WAYPOINTS

    csv = _csv(tmp_path / "big.csv", MAX_WAYPOINTS + 1)
    rc = ndoctl(["load", str(csv), "--socket", str(tmp_path / "none.sock")])  # no daemon there
    err = capsys.readouterr().err
    assert rc == 2, err
    assert f"at most {MAX_WAYPOINTS}" in err and "[limit]" in err


@pytest.fixture(scope="module")
def ndod(tmp_path_factory):
    d = Ndod(tmp_path_factory.mktemp("sockets"))
    yield d
    d.stop()


def test_idle_connections_do_not_lock_status_out(ndod, capsys):
    held = [_connect(ndod.sock) for _ in range(MAX_CLIENTS + 4)]
    try:
        # the 4 beyond the slots have been dealt with once 4 of the held hear something: the longest
        # idle told why they give way (or, before issue 23, the 4 newest answered busy)
        assert _until(lambda: len(select.select(held, [], [], 0)[0]) >= 4)
        rc = ndoctl(["status", "--json", "--socket", str(ndod.sock)])
        out = capsys.readouterr()
        assert rc == 0, out.out + out.err
        assert json.loads(out.out)["result"]["state"] == "IDLE"
    finally:
        for s in held:
            s.close()


def test_a_file_at_the_waypoint_bound_loads(ndod, tmp_path, capsys):
    from ndoarm.daemon.plans import MAX_WAYPOINTS

    csv = _csv(tmp_path / "bound.csv", MAX_WAYPOINTS)
    rc = ndoctl(["load", str(csv), "--json", "--socket", str(ndod.sock)])
    out = capsys.readouterr()
    assert rc == 0, out.out + out.err
    res = json.loads(out.out)["result"]
    assert res["name"] == "bound" and res["samples"] >= MAX_WAYPOINTS
    assert res["duration_s"] == pytest.approx((MAX_WAYPOINTS - 1) / 1000.0)
