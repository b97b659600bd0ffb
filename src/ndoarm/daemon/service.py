"""ndod's service process: the control socket, trajectory loading and plan building, recording streams.

Forked by ndod before the loop starts, it shares nothing with the loop's interpreter: requests reach the
loop through ``link`` (bounded work per cycle), telemetry is read from the ring in shared memory. It
never opens a path a client names: ``load`` carries the waypoints, ``record`` streams rows to the client,
which writes its own file. Signals are the loop's business: this process ignores them and exits when
the loop's end of the pipe closes.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ndoarm.daemon.api import now_iso
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.link import ServiceLink
from ndoarm.daemon.machine import Event, allowed_by_name, reason
from ndoarm.daemon.plans import TrajectoryStore, waypoints_from_request
from ndoarm.daemon.safety import State
from ndoarm.daemon.server import Server
from ndoarm.daemon.slots import Session
from ndoarm.daemon.streaming import check_setpoint
from ndoarm.ipc import IpcError
from ndoarm.telemetry import COLUMNS, Ring
from ndoarm.telemetry.wire import ENCODING, encode_rows
from ndoarm.trajectory import TrajectoryError, Waypoints

if TYPE_CHECKING:
    from ndoarm.daemon.config import DaemonConfig

RECORD_BATCH_S = 0.05  # a recording stream sends what the ring gained this often (CHOSEN)
DAEMON_VERBS = ("enable", "disable", "stop", "estop", "reset")


class Handler:
    """cmd, args -> result (or an iterator, for a stream); raises IpcError with the loop's own codes."""

    def __init__(
        self,
        store: TrajectoryStore,
        link: ServiceLink,
        ring: Ring,
        main_pid: int,
        cfg: DaemonConfig,
        state_dir: Path | None = None,
    ) -> None:
        self.store = store
        self.cfg = cfg
        # streaming: each connection's step check runs from its own last accepted setpoint; its first one
        # in a stream from the stream's newest accepted target (the start pose until there is one)
        self.sp_lock = threading.Lock()
        self.sp_stream = 0  # which stream (stream_begin) the targets belong to
        self.sp_last: tuple[float, float, float] | None = None  # the newest accepted target, any connection
        self.sp_accepted = 0
        link.setpoint_gap_s = cfg.controller.period  # at most one setpoint reaches the loop per cycle
        self.state_dir = state_dir  # where `gains --save` writes (ndod's --state-dir)
        self.live: Any = None  # the PlotJuggler stream (telemetry/live.py), if configured
        self.ros2: Any = None  # the ROS 2 bridge (ros2/bridge.py), if configured
        self.foxglove: Any = None  # the Foxglove server (telemetry/foxglove.py), if configured
        self.link = link
        self.ring = ring
        self.main_pid = main_pid
        self.streams = 0
        self.server: Server | None = None

    def __call__(self, cmd: str, args: dict[str, Any], session: Session | None = None) -> Any:
        try:
            return self._dispatch(cmd, args, session)
        except RequestError as exc:
            raise IpcError(exc.code, exc.message) from None
        except TrajectoryError as exc:
            raise IpcError("invalid_trajectory", str(exc)) from None

    def _dispatch(self, cmd: str, args: dict[str, Any], session: Session | None) -> Any:
        if cmd == "ping":
            return {"pong": True, "pid": self.main_pid}
        if cmd == "status":
            return {**self.link.snapshot("status"), "recording_streams": self.streams}
        if cmd == "stats":
            out = dict(self.link.snapshot("stats"))
            if self.server is not None:
                out["ipc"] = dict(self.server.counters)
            if self.live is not None:
                out["telemetry_live"] = dict(self.live.counters)
            if self.ros2 is not None:
                out["ros2"] = {**self.ros2.counters, "refused": dict(self.ros2.counters["refused"])}
            if self.foxglove is not None:
                out["foxglove"] = dict(self.foxglove.counters)
            out["setpoints_coalesced"] = self.link.sp_coalesced  # newer ones came before the loop took them
            out["setpoints_forwarded"] = self.link.sp_forwarded  # to the loop: at most one per period
            return out
        if cmd == "list":
            return self.store.listing()
        if cmd == "load":
            return self.store.load(args["name"], _waypoints(args), args.get("replace", False))
        if cmd == "unload":
            return self.store.unload(args["name"])
        if cmd == "start":
            return self._start(args.get("trajectory", "paper"))
        if cmd in DAEMON_VERBS:
            return self.link.call(cmd)
        if cmd == "home":
            return self.link.call("home", {"joints": _joints(args.get("joints")), "at": now_iso()})
        if cmd == "zero":
            a = {"joint": args.get("joint"), "pose": args.get("pose"), "frame": bool(args.get("frame"))}
            return self.link.call("zero", {**a, "at": now_iso()})
        if cmd == "clear_faults":
            return self.link.call("clear_faults")
        if cmd == "gains":
            return self._gains(args)
        if cmd == "stream_begin":
            res = self.link.call("stream_begin")
            with self.sp_lock:
                self.sp_stream += 1
                self.sp_last = tuple(res["from_q"])
                self.sp_accepted = 0
            return res
        if cmd == "setpoint":
            return self._setpoint(args, {} if session is None else session.values)
        if cmd == "stream_end":
            return self.link.call("stream_end")
        if cmd == "record":
            return self._record()
        raise IpcError("unknown_command", cmd)

    def _gains(self, args: dict[str, Any]) -> Any:
        """Show, or validate a change here (the loop only swaps the law), apply it, and with ``save``
        write it to the state directory for the next start."""
        shown = self.link.call("gains_show")
        changes = args.get("set") or {}
        if not changes:
            return shown
        import yaml

        from ndoarm.config import ConfigError, parse_yaml
        from ndoarm.control.gains import parse_controller
        from ndoarm.daemon.gains import change, gains_path, save

        try:
            parsed = {str(k): parse_yaml(v) if isinstance(v, str) else v for k, v in changes.items()}
            current = parse_controller(shown["gains"], hbar=self.cfg.controller.hbar)
            new, diff, ev = change(current, parsed, self.cfg.safety.torque_limit, self.store.nominal)
        except (ConfigError, yaml.YAMLError) as exc:
            raise IpcError("bad_argument", f"gains: {exc}") from None
        res = self.link.call("gains_set", {"config": new, "diff": diff})
        out = {**res, "observer_eigenvalues": ev, "saved": None}
        if args.get("save"):
            if self.state_dir is None:
                raise IpcError(
                    "refused", "gains applied but not saved: ndod has no state directory (--state-dir)"
                )
            p = gains_path(self.state_dir, self.cfg.bus.channel)
            save(p, new)
            out["saved"] = str(p)
        return out

    def _setpoint(self, args: dict[str, Any], mine: dict[str, Any]) -> Any:
        """Checked here (limits, the per-step bound from this connection's previous accepted one: its
        first from the stream's newest target), answered at once, then forwarded to the loop without
        waiting for it, coalesced to one per loop period (daemon/link.py, daemon/streaming.py)."""
        st = self.link.snapshot("status")
        why = allowed_by_name(st["state"], Event.SETPOINT)  # the state table's guard (daemon/machine.py)
        if why is not None or self.sp_last is None:
            raise IpcError("bad_state", why or reason(State[st["state"]], Event.SETPOINT))
        sf = self.cfg.safety
        with self.sp_lock:
            prev = mine.get("sp_prev") if mine.get("sp_stream") == self.sp_stream else None
            try:
                q, qd, qdd = check_setpoint(
                    args,
                    prev or self.sp_last,
                    sf.position_limits,
                    sf.velocity_limit,
                    self.cfg.streaming.max_step,
                )
            except ValueError as exc:
                raise IpcError("refused", f"setpoint refused: {exc}") from None
            mine["sp_stream"], mine["sp_prev"] = self.sp_stream, q
            self.sp_last = q
            self.sp_accepted += 1
            n = self.sp_accepted
        self.link.send_setpoint({"q": q, "qd": qd, "qdd": qdd})
        return {"accepted": n}

    def _start(self, name: str) -> Any:
        self.store.get(name)  # an unknown name is the first thing to say
        st = self.link.snapshot("status", max_age=0.0)
        why = allowed_by_name(st["state"], Event.START)  # before the plan is built; the loop checks again
        if why is not None:
            raise IpcError("bad_state", why)
        from_q = tuple(st["hold_q"])
        plan, n = self.store.plan(name, from_q)  # the heavy part, here and not in the loop
        pid = self.link.send_plan(plan)
        return self.link.call(
            "start", {"plan_id": pid, "approach_n": n, "name": name, "from_q": list(from_q)}, timeout=5.0
        )

    def _record(self) -> Iterator[dict[str, Any]]:
        ring = self.ring
        nxt = ring.count
        self.streams += 1
        try:
            yield {"columns": list(COLUMNS), "from_row": nxt, "encoding": ENCODING}
            while True:
                time.sleep(RECORD_BATCH_S)
                rows, nxt, lost = ring.read(nxt)
                yield encode_rows(rows, lost)
        finally:
            self.streams -= 1


def _waypoints(args: dict[str, Any]) -> Waypoints:
    """A load's waypoints: a binary body (rows of t, q[, qd[, qdd]], the server read it) or JSON lists."""
    a = args.get("binary")
    if a is None:
        return waypoints_from_request(args)
    cols = a.shape[1]
    return Waypoints(a[:, 0], a[:, 1:4], a[:, 4:7] if cols >= 7 else None, a[:, 7:10] if cols == 10 else None)


def _joints(v: Any) -> list[int] | None:
    if v is None:
        return None
    if not isinstance(v, list) or not all(
        isinstance(i, int) and not isinstance(i, bool) and 0 <= i <= 2 for i in v
    ):
        raise IpcError("bad_request", f"joints: expected a list of joint indices 0..2, got {v!r:.60}")
    return v


def serve(server: Server, handler: Handler, log: Any) -> None:
    """The service process's main: never returns (exits when the loop is gone)."""
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGQUIT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    handler.server = server
    server.serve()
    log.info("service_started", pid=os.getpid())
    while not server.stopped.wait(1.0):
        pass
    os._exit(0)
