"""The Python client of ndod (docs/client.md; ndoctl uses it): one connection to the daemon's control
socket, a method per request, trajectories from arrays, telemetry as an iterator of rows.

    from ndoarm.client import Arm
    with Arm(config="sim") as arm:
        arm.home()
        arm.enable()
        arm.load("wave", t=[0, 1, 2], q=[[0, -1.2, 0], [0.2, -1.0, 0.3], [0, -1.2, 0]])
        arm.start("wave")
        for row in arm.telemetry(seconds=2.0):
            print(row["t"], row["q1"], row["tau1"])

Errors are ``ArmError`` (code, message): the daemon's refusals (``bad_state``, ``refused``, ...) and
the connection's (``no_daemon``, ``timeout``, ``untrusted_server``, ...). Imports nothing heavy
(numpy only when telemetry rows are decoded or waypoints loaded)."""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from ndoarm.ipc import MAX_DURATION_S, MAX_WAYPOINTS, Client, IpcError

ArmError = IpcError


def _rows3(x: Any, name: str, n: int) -> Any:
    import numpy as np

    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim != 2 or a.shape[1] != 3:
        raise ArmError("bad_argument", f"{name}: expected rows of 3 numbers (one per joint)")
    if len(a) != n:
        raise ArmError("bad_argument", f"{name}: {len(a)} rows, but t has {n}")
    return a


def waypoint_body(t: Any, q: Any, qd: Any = None, qdd: Any = None) -> tuple[dict[str, int], bytes]:
    """The ``load`` request's binary body (ipc.py): (its {rows, columns}, the float64 rows), after the
    checks that need no daemon: shapes, finite times, and the daemon's bounds (MAX_WAYPOINTS rows,
    MAX_DURATION_S), each named, before anything is sent."""
    import numpy as np

    try:
        tt = np.asarray(t, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ArmError("bad_argument", "t: expected a list of times in seconds") from None
    n = len(tt)
    if n > MAX_WAYPOINTS:
        raise ArmError("limit", f"{n} waypoints: at most {MAX_WAYPOINTS} per trajectory (the daemon's bound)")
    if not np.isfinite(tt).all():
        raise ArmError("bad_argument", "t: every time must be a finite number")
    if n >= 2 and tt[-1] - tt[0] > MAX_DURATION_S:
        span = tt[-1] - tt[0]
        raise ArmError(
            "limit", f"lasts {span:g} s, at most {MAX_DURATION_S:g} s per trajectory (the daemon's bound)"
        )
    if qdd is not None and qd is None:
        raise ArmError("bad_argument", "qdd given without qd")
    cols = [tt[:, None]] + [_rows3(x, k, n) for x, k in ((q, "q"), (qd, "qd"), (qdd, "qdd")) if x is not None]
    a = np.ascontiguousarray(np.hstack(cols), dtype="<f8")
    return {"rows": n, "columns": a.shape[1]}, a.tobytes()


class Arm:
    """A connection to ndod. ``socket`` (a path), else the socket of the daemon's ``config`` (and
    ``bus``, if it was started with --bus), found as ndod finds it."""

    def __init__(
        self,
        socket: str | Path | None = None,
        *,
        config: str = "sim",
        bus: str | None = None,
        timeout: float = 10.0,
    ) -> None:
        if socket:
            self.path = Path(socket)
        else:
            from ndoarm.ipc.settings import config_socket  # the config's YAML: only when asked

            self.path = config_socket(config, bus)
        self.timeout = timeout
        self._c: Client | None = None

    # -- the connection --------------------------------------------------------------------------------

    def connect(self) -> Arm:
        if self._c is None:
            self._c = Client(self.path, timeout=self.timeout).connect()
        return self

    def close(self) -> None:
        if self._c is not None:
            self._c.close()
            self._c = None

    def __enter__(self) -> Arm:
        return self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def call(self, cmd: str, **args: Any) -> Any:
        """One request, its result (ArmError on a refusal); None-valued arguments are left out."""
        self.connect()
        assert self._c is not None
        return self._c.call(cmd, **{k: v for k, v in args.items() if v is not None})

    # -- the requests ------------------------------------------------------------------------------------

    def status(self) -> dict[str, Any]:
        return self.call("status")

    def stats(self) -> dict[str, Any]:
        return self.call("stats")

    def enable(self) -> Any:
        return self.call("enable")

    def disable(self) -> Any:
        return self.call("disable")

    def start(self, trajectory: str = "paper") -> Any:
        return self.call("start", trajectory=trajectory)

    def stop(self) -> Any:
        return self.call("stop")

    def estop(self) -> Any:
        return self.call("estop")

    def reset(self) -> Any:
        return self.call("reset")

    def home(self, joints: Sequence[int] | None = None, wait: bool = True, timeout: float = 300.0) -> dict:
        """Home the joints (all by default); with ``wait``, until the guided moves are over. Returns the
        status at the end; ArmError("refused") if a joint is left unhomed."""
        self.call("home", joints=list(joints) if joints else None)
        st = self.status()
        t_end = time.monotonic() + timeout
        while wait and st["state"] == "HOMING" and time.monotonic() < t_end:
            time.sleep(0.1)
            st = self.status()
        left = [
            j["name"]
            for i, j in enumerate(st["joints"])
            if i in (joints or (0, 1, 2)) and not j["homing_homed"]
        ]
        if wait and left:
            raise ArmError("refused", f"not homed: {', '.join(left)} ({st['state']}: {st['fault']})")
        return st

    def zero(self, joint: int, pose: float | None = None, frame: bool = False) -> Any:
        return self.call("zero", joint=joint, pose=None if pose is None else float(pose), frame=frame)

    def clear_faults(self) -> Any:
        return self.call("clear_faults")

    # -- streaming setpoints (docs/client.md) --------------------------------------------------------------

    def stream_begin(self) -> dict[str, Any]:
        """HOLD -> STREAMING: the reference follows ``setpoint`` from the held pose."""
        return self.call("stream_begin")

    def setpoint(
        self, q: Sequence[float], qd: Sequence[float] | None = None, qdd: Sequence[float] | None = None
    ) -> dict[str, Any]:
        """One setpoint (rad, rad/s, rad/s^2); ArmError("refused") names the limit or the step bound it
        broke (the motion goes on to the previous one)."""
        return self.call(
            "setpoint",
            q=[float(x) for x in q],
            qd=None if qd is None else [float(x) for x in qd],
            qdd=None if qdd is None else [float(x) for x in qdd],
        )

    def stream_end(self) -> dict[str, Any]:
        """STREAMING -> a smooth stop to rest -> HOLD."""
        return self.call("stream_end")

    def trajectories(self) -> list[dict[str, Any]]:
        return self.call("list")

    def load(
        self,
        name: str,
        t: Sequence[float],
        q: Sequence[Sequence[float]],
        qd: Sequence[Sequence[float]] | None = None,
        qdd: Sequence[Sequence[float]] | None = None,
        replace: bool = False,
    ) -> dict[str, Any]:
        """Store waypoints (arrays or lists: t (n,), q / qd / qdd (n, 3)) under ``name``; the daemon
        validates them as a file's. Sent as a binary body (float64 rows); at most MAX_WAYPOINTS rows and
        MAX_DURATION_S, refused here (``limit``) before anything is sent."""
        spec, body = waypoint_body(t, q, qd, qdd)
        self.connect()
        assert self._c is not None
        extra = {"replace": True} if replace else {}
        return self._c.call_body("load", body, name=name, binary=spec, **extra)

    def unload(self, name: str) -> Any:
        return self.call("unload", name=name)

    def wait_state(self, state: str, timeout: float = 60.0) -> dict[str, Any]:
        t_end = time.monotonic() + timeout
        st = self.status()
        while st["state"] != state:
            if time.monotonic() > t_end:
                raise ArmError("timeout", f"state {st['state']} after {timeout:g} s, not {state}")
            time.sleep(0.02)
            st = self.status()
        return st

    # -- telemetry --------------------------------------------------------------------------------------

    def telemetry_batches(self) -> Iterator[tuple[Any, int]]:
        """(rows as a float64 array (n, NCOL), rows lost since the last batch), every ~50 ms, on a
        connection of its own, until the caller stops iterating or the daemon closes."""
        from ndoarm.telemetry import COLUMNS
        from ndoarm.telemetry.wire import decode_rows  # numpy: only here

        c = Client(self.path, timeout=self.timeout).connect()
        try:
            stream = c.stream("record")
            head = next(stream)
            if head.get("columns") != list(COLUMNS):
                raise ArmError("bad_stream", "the daemon's telemetry columns differ from this client's")
            for item in stream:
                yield decode_rows(item), int(item.get("lost", 0))
        finally:
            c.close()

    def telemetry(self, seconds: float | None = None) -> Iterator[dict[str, float]]:
        """Every loop cycle's row as {column: value} (docs/client.md lists the columns), for ``seconds``
        or until the caller stops."""
        from ndoarm.telemetry import COLUMNS

        t_end = None if seconds is None else time.monotonic() + seconds
        for rows, _ in self.telemetry_batches():
            for r in rows:
                yield dict(zip(COLUMNS, (float(x) for x in r), strict=True))
            if t_end is not None and time.monotonic() >= t_end:
                return
