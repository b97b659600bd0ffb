"""The pipes between ndod's control loop and its service process.

control (duplex, pickled tuples)
  service -> loop: ("req", id, kind, args) | ("status", id) | ("stats", id)
  loop -> service: ("ans", id, ok, result | (code, message))
bulk (service -> loop, raw bytes): a plan as b"P" + (plan id, samples) + name, then b"C" + plan id +
  float64 rows (q, qd, qdd) in order. The loop reads at most BULK_PER_CYCLE chunks and CTRL_PER_CYCLE
  control messages a cycle: what a request can cost the loop is bounded, whatever a client does.

A closed pipe on either side means the other process is gone: the loop faults (zero torque, exit motor
mode) and ends; the service process exits.
"""

from __future__ import annotations

import select
import struct
import threading
import time
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.loop import Daemon
from ndoarm.daemon.requests import Request
from ndoarm.trajectory import Sampled

BULK_PER_CYCLE = 4  # plan chunks the loop copies per cycle (CHOSEN: ~0.25 MB, tens of us)
CTRL_PER_CYCLE = 8  # control messages the loop reads per cycle (CHOSEN)
CHUNK_ROWS = 910  # rows of 9 float64 per chunk: just under 64 KiB
STATUS_MAX_AGE_S = 0.02  # the service answers status from a snapshot at most this old (CHOSEN)
STATS_MAX_AGE_S = 0.1
SETPOINT_GAP_S = 0.001  # setpoints reach the loop at most this often: one per period (the Handler sets it)
_HEAD = struct.Struct("<QQ")
_ID = struct.Struct("<Q")


class _Assembly:
    def __init__(self, name: str, n: int) -> None:
        self.name = name
        self.rows = np.empty((n, 9))
        self.filled = 0

    @property
    def done(self) -> bool:
        return self.filled == len(self.rows)


class LoopLink:
    """The loop's end: pumped once per cycle by ``Daemon._poll_request``."""

    def __init__(self, ctrl: Connection, bulk: Connection) -> None:
        self.ctrl = ctrl
        self.bulk = bulk
        self.plans: dict[int, _Assembly] = {}
        self.waiting: list[tuple[float, int, dict[str, Any]]] = []  # start requests for unfinished plans
        self.lost = False
        # one poll object, kept: ~0.4 us a cycle against ~6 us for two Connection.poll(0) (a selector each)
        self._poll = select.poll()
        for c in (ctrl, bulk):
            self._poll.register(c.fileno(), select.POLLIN | select.POLLHUP)

    def _ready(self, conn: Connection) -> bool:
        return any(fd == conn.fileno() for fd, _ in self._poll.poll(0))

    def pump(self, d: Daemon) -> None:
        if self.lost:
            return
        try:
            if not self._poll.poll(0) and not self.waiting:
                return  # the usual cycle: nothing from the service process
            for _ in range(BULK_PER_CYCLE):
                if not self._ready(self.bulk):
                    break
                self._chunk(self.bulk.recv_bytes(), d.T)
            for _ in range(CTRL_PER_CYCLE):
                if not self._ready(self.ctrl):
                    break
                self._control(self.ctrl.recv(), d)
            self._release_waiting(d)
        except (EOFError, OSError):
            self.lost = True
            d.requests.put(Request("service_lost", {}))

    def _chunk(self, raw: bytes, period: float) -> None:
        if raw[:1] == b"P":
            pid, n = _HEAD.unpack_from(raw, 1)
            self.plans = {
                pid: _Assembly(raw[1 + _HEAD.size :].decode(), n)
            }  # a newer plan replaces any other
            return
        (pid,) = _ID.unpack_from(raw, 1)
        a = self.plans.get(pid)
        if a is None:
            return
        rows = np.frombuffer(raw, dtype=np.float64, offset=1 + _ID.size).reshape(-1, 9)
        a.rows[a.filled : a.filled + len(rows)] = rows
        a.filled += len(rows)

    def _control(self, msg: tuple[Any, ...], d: Daemon) -> None:
        kind, rid = msg[0], msg[1]
        if kind == "status":
            self._answer(rid, True, d.status())
        elif kind == "stats":
            self._answer(rid, True, d.stats_summary())
        elif kind == "sp":  # a streaming setpoint: no answer (the service checked it)
            d.streams.take(msg[2])
        elif kind == "req":
            what, args = msg[2], msg[3]
            if what == "start":
                self.waiting.append((time.monotonic() + 2.0, rid, args))
            else:
                d.requests.put(Request(what, args, on_done=lambda r, rid=rid: self._finish(rid, r)))

    def _release_waiting(self, d: Daemon) -> None:
        keep = []
        for deadline, rid, args in self.waiting:
            a = self.plans.get(args["plan_id"])
            if a is not None and a.done:
                r = a.rows
                plan = Sampled(a.name, d.T, r[:, 0:3], r[:, 3:6], r[:, 6:9])
                del self.plans[args["plan_id"]]
                req_args = {**args, "plan": plan, "from_q": tuple(args["from_q"])}
                d.requests.put(Request("start", req_args, on_done=lambda r, rid=rid: self._finish(rid, r)))
            elif time.monotonic() > deadline:
                self._answer(rid, False, ("retry", "the plan did not arrive in time; start again"))
            else:
                keep.append((deadline, rid, args))
        self.waiting = keep

    def _finish(self, rid: int, req: Request) -> None:
        if req.error is not None:
            self._answer(rid, False, (req.error.code, req.error.message))
        else:
            self._answer(rid, True, req.result)

    def _answer(self, rid: int, ok: bool, payload: Any) -> None:
        try:
            self.ctrl.send(("ans", rid, ok, payload))
        except OSError:
            self.lost = True


class ServiceLink:
    """The service process's end: blocking calls into the loop from any server thread. One ordinary
    request is in flight at a time; an e-stop never waits for it. Status and stats come from snapshots
    (at most STATUS_MAX_AGE_S / STATS_MAX_AGE_S old), so a flood of them costs the loop nothing more."""

    def __init__(self, ctrl: Connection, bulk: Connection, on_lost: Any) -> None:
        self.ctrl = ctrl
        self.bulk = bulk
        self.on_lost = on_lost
        self._send_lock = threading.Lock()
        self._bulk_lock = threading.Lock()
        self._one = threading.Lock()  # ordinary requests, one at a time
        self._ids = iter(range(1, 1 << 62))
        self._waiters: dict[int, list[Any]] = {}
        # kind -> (when, value, the request generation its read began in): a request ends a generation,
        # so a read in flight across one is not served to readers after it (they see its effect)
        self._snap: dict[str, tuple[float, Any, int]] = {}
        self._gen = 0
        self._snap_locks = {"status": threading.Lock(), "stats": threading.Lock()}
        self._sp: dict[str, Any] | None = None  # the newest streaming setpoint not yet forwarded
        self._sp_lock = threading.Lock()
        self._sp_ready = threading.Event()
        self.sp_coalesced = 0
        self.sp_forwarded = 0
        self.setpoint_gap_s = SETPOINT_GAP_S  # the loop's period (service.Handler sets it from the config)
        threading.Thread(target=self._reader, name="ndod-link", daemon=True).start()
        threading.Thread(target=self._setpoints, name="ndod-setpoints", daemon=True).start()

    def _reader(self) -> None:
        try:
            while True:
                _, rid, ok, payload = self.ctrl.recv()
                w = self._waiters.pop(rid, None)
                if w is not None:
                    w[1], w[2] = ok, payload
                    w[0].set()
        except (EOFError, OSError):
            self.on_lost()

    def _roundtrip(self, msg: tuple[Any, ...], timeout: float) -> Any:
        rid = msg[1]
        w = [threading.Event(), False, None]
        self._waiters[rid] = w
        with self._send_lock:
            self.ctrl.send(msg)
        if not w[0].wait(timeout):
            self._waiters.pop(rid, None)
            raise RequestError("timeout", f"the control loop did not answer {msg[0]} within {timeout:g} s")
        if not w[1]:
            code, message = w[2]
            raise RequestError(code, message)
        return w[2]

    def call(self, kind: str, args: dict[str, Any] | None = None, timeout: float = 2.0) -> Any:
        msg = ("req", next(self._ids), kind, args or {})
        try:
            if kind == "estop":
                return self._roundtrip(msg, timeout)
            if not self._one.acquire(timeout=timeout):
                raise RequestError("busy", f"another request is being carried out; {kind} not sent")
            try:
                return self._roundtrip(msg, timeout)
            finally:
                self._one.release()
        finally:
            self._gen += 1  # a status read after a request sees its effect
            self._snap.pop("status", None)

    def snapshot(self, kind: str, max_age: float | None = None) -> Any:
        """``status`` or ``stats`` from the loop, at most ``max_age`` old (0: fresh)."""
        age = (STATUS_MAX_AGE_S if kind == "status" else STATS_MAX_AGE_S) if max_age is None else max_age
        with self._snap_locks[kind]:  # concurrent askers share one round trip
            t, val, gen = self._snap.get(kind, (-1e9, None, -1))
            if gen == self._gen and time.monotonic() - t <= age:
                return val
            gen = self._gen
            val = self._roundtrip((kind, next(self._ids)), 2.0)
            self._snap[kind] = (time.monotonic(), val, gen)
            return val

    def send_setpoint(self, sp: dict[str, Any]) -> None:
        """Forward a checked setpoint to the loop without waiting: the newest one, at most one per
        ``setpoint_gap_s`` (the loop's period), from every client together: a faster stream is
        coalesced (the newest wins), so the loop's cost stays bounded."""
        with self._sp_lock:
            if self._sp is not None:
                self.sp_coalesced += 1
            self._sp = sp
        self._sp_ready.set()

    def _setpoints(self) -> None:
        while True:
            self._sp_ready.wait()
            self._sp_ready.clear()
            with self._sp_lock:
                sp, self._sp = self._sp, None
            if sp is None:
                continue
            try:
                with self._send_lock:
                    self.ctrl.send(("sp", 0, sp))
            except OSError:
                return
            self.sp_forwarded += 1
            time.sleep(self.setpoint_gap_s)

    def send_plan(self, plan: Sampled) -> int:
        """Copy a plan to the loop in chunks; returns its id for the ``start`` request."""
        pid = next(self._ids)
        rows = np.concatenate([plan.q, plan.qd, plan.qdd], axis=1).astype(np.float64)
        with self._bulk_lock:
            self.bulk.send_bytes(b"P" + _HEAD.pack(pid, len(rows)) + plan.name.encode())
            for i in range(0, len(rows), CHUNK_ROWS):
                self.bulk.send_bytes(b"C" + _ID.pack(pid) + rows[i : i + CHUNK_ROWS].tobytes())
        return pid
