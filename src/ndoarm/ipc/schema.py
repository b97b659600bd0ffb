"""The control socket's requests: the schema every request is validated against before a handler sees
it, the bounds of a trajectory the clients check before they send one, and the protocol's error."""

from __future__ import annotations

from typing import Any

# the daemon's bounds of one trajectory (daemon/plans.py holds the same; tests/test_sockets.py checks it):
# clients check them before sending
MAX_WAYPOINTS = 300_000  # rows of one waypoint set (CHOSEN: a 1 kHz file of 300 s)
MAX_DURATION_S = 600.0  # one trajectory (CHOSEN)
BODY_COLUMNS = (4, 7, 10)  # t, q[, qd[, qdd]]

# cmd -> {arg: (type, required)}
SCHEMA: dict[str, dict[str, tuple[type, bool]]] = {
    "status": {},
    "enable": {},
    "disable": {},
    "start": {"trajectory": (str, False)},
    "stop": {},
    "estop": {},
    "reset": {},
    "load": {  # t and q as JSON lists, or a binary body (binary: {rows, columns}): _check_load
        "name": (str, True),
        "t": (list, False),
        "q": (list, False),
        "binary": (dict, False),
        "qd": (list, False),
        "qdd": (list, False),
        "replace": (bool, False),
    },
    "unload": {"name": (str, True)},
    "list": {},
    "stats": {},
    "record": {},
    "home": {"joints": (list, False)},
    "zero": {"joint": (int, True), "pose": (float, False), "frame": (bool, False)},
    "clear_faults": {},
    "gains": {"set": (dict, False), "save": (bool, False)},
    "stream_begin": {},
    "stream_end": {},
    "setpoint": {"q": (list, True), "qd": (list, False), "qdd": (list, False)},
    "ping": {},
}


class IpcError(Exception):
    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


def validate(req: Any) -> tuple[str, dict[str, Any], Any]:
    """(cmd, args, id) of a well-formed request, else IpcError naming what is wrong."""
    if not isinstance(req, dict):
        raise IpcError("bad_request", f"a request is a JSON object, got {type(req).__name__}")
    unknown = sorted(set(req) - {"cmd", "args", "id"})
    if unknown:
        raise IpcError("bad_request", f"unknown field {unknown[0]!r} (fields: cmd, args, id)")
    rid = req.get("id")
    if rid is not None and (isinstance(rid, bool) or not isinstance(rid, int | str)):
        raise IpcError("bad_request", "id must be an integer or a string")
    cmd = req.get("cmd")
    if not isinstance(cmd, str):
        raise IpcError("bad_request", "cmd must be a string")
    if cmd not in SCHEMA:
        raise IpcError("unknown_command", f"unknown cmd {cmd[:40]!r}; expected one of {', '.join(SCHEMA)}")
    args = req.get("args", {})
    if args is None:
        args = {}
    if not isinstance(args, dict):
        raise IpcError("bad_request", f"args must be an object, got {type(args).__name__}")
    schema = SCHEMA[cmd]
    for k, v in args.items():
        if k not in schema:
            allowed = ", ".join(schema) or "none"
            raise IpcError("bad_argument", f"{cmd}: unknown argument {str(k)[:40]!r} (allowed: {allowed})")
        typ, _ = schema[k]
        if not isinstance(v, typ) or (isinstance(v, bool) and typ is not bool):
            raise IpcError("bad_argument", f"{cmd}: {k} must be a {typ.__name__}, got {type(v).__name__}")
        if typ is str and (not v or len(v) > 4096 or "\0" in v):
            raise IpcError(
                "bad_argument", f"{cmd}: {k} must be a non-empty string without NUL, <= 4096 chars"
            )
    for k, (_, required) in schema.items():
        if required and k not in args:
            raise IpcError("bad_argument", f"{cmd}: missing argument {k!r}")
    if cmd == "load":
        _check_load(args)
    return cmd, args, rid


def _check_load(args: dict[str, Any]) -> None:
    """Waypoints as JSON lists (t, q[, qd[, qdd]]) or announced as a binary body, not both; a body's
    size is within the bounds before a byte of it is read."""
    spec = args.get("binary")
    lists = sorted(k for k in ("t", "q", "qd", "qdd") if k in args)
    if spec is None:
        for k in ("t", "q"):
            if k not in args:
                raise IpcError("bad_argument", f"load: missing argument {k!r} (or a binary body)")
        return
    if lists:
        raise IpcError("bad_argument", f"load: a binary body or {', '.join(lists)} as lists, not both")
    if set(spec) != {"rows", "columns"}:
        raise IpcError("bad_argument", "load: binary must be {rows: N, columns: 4 | 7 | 10}")
    rows, cols = spec["rows"], spec["columns"]
    if isinstance(rows, bool) or not isinstance(rows, int) or rows < 1:
        raise IpcError("bad_argument", f"load: binary rows must be a positive integer, got {rows!r:.40}")
    if isinstance(cols, bool) or cols not in BODY_COLUMNS:
        raise IpcError("bad_argument", f"load: binary columns must be 4, 7 or 10, got {cols!r:.40}")
    if rows > MAX_WAYPOINTS:
        raise IpcError("limit", f"load: {rows} waypoints: at most {MAX_WAYPOINTS} per trajectory")
