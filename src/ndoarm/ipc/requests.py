"""The control socket's requests: the schema every request's arguments are checked against before a
handler sees them (a dataclass per command, on config/schema.py's machinery, as the config file's), and
``validate``, which the daemon's server calls on each request line."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Annotated, Any

from ndoarm.config.files import ConfigError
from ndoarm.config.schema import FieldError, Key, load
from ndoarm.ipc.schema import BODY_COLUMNS, MAX_WAYPOINTS, IpcError

Text = Annotated[str, Key("a name", lo=1, expect="a non-empty string without NUL, <= 4096 chars")]
Numbers = Annotated[tuple[Any, ...], Key("a list of numbers (checked by the trajectory's validation)")]


@dataclass(frozen=True, slots=True)
class NoArgs:
    pass


@dataclass(frozen=True, slots=True)
class StartArgs:
    trajectory: Annotated[str | None, Key("the loaded trajectory to run (default: paper)")] = None


@dataclass(frozen=True, slots=True)
class BinarySpec:
    rows: Annotated[int, Key("waypoints in the body", "rows", 1)]
    columns: Annotated[int, Key("t, q[, qd[, qdd]]", "columns", choices=None, expect="4, 7 or 10")]

    def __post_init__(self) -> None:
        if self.columns not in BODY_COLUMNS:
            raise FieldError("columns", f"expected 4, 7 or 10, got {self.columns!r}")


@dataclass(frozen=True, slots=True)
class LoadArgs:  # t and q as JSON lists, or a binary body (binary: {rows, columns}): _check_load
    name: Text
    t: Numbers | None = None
    q: Numbers | None = None
    binary: BinarySpec | None = None
    qd: Numbers | None = None
    qdd: Numbers | None = None
    replace: Annotated[bool, Key("replace a trajectory of that name")] = False


@dataclass(frozen=True, slots=True)
class NameArgs:
    name: Text


@dataclass(frozen=True, slots=True)
class HomeArgs:
    joints: Annotated[tuple[Any, ...] | None, Key("the joints to home (default: all)")] = None


@dataclass(frozen=True, slots=True)
class ZeroArgs:
    joint: Annotated[int, Key("the joint held at its pose", "", 0, 2, expect="a joint index 0, 1 or 2")]
    pose: Annotated[
        float | None, Key("its angle there (default: the configured pose)", "rad", -12.5, 12.5)
    ] = None
    frame: Annotated[bool, Key("zero the arm's frame rather than one joint")] = False


@dataclass(frozen=True, slots=True)
class GainsArgs:
    set: Annotated[dict[str, Any] | None, Key("gains to change: {'reaching.k2': [..], ..}")] = None
    save: Annotated[bool, Key("write them to the state directory")] = False


@dataclass(frozen=True, slots=True)
class SetpointArgs:  # the numbers' own checks (finite, limits, step): daemon/streaming.py check_setpoint
    q: Annotated[tuple[Any, ...], Key("joint angles", "rad")]
    qd: Annotated[tuple[Any, ...] | None, Key("joint velocities", "rad/s")] = None
    qdd: Annotated[tuple[Any, ...] | None, Key("joint accelerations", "rad/s^2")] = None


# cmd -> its arguments' schema (config/schema.py: the same machinery as the config file's)
REQUESTS: dict[str, type] = {
    "status": NoArgs,
    "enable": NoArgs,
    "disable": NoArgs,
    "start": StartArgs,
    "stop": NoArgs,
    "estop": NoArgs,
    "reset": NoArgs,
    "load": LoadArgs,
    "unload": NameArgs,
    "list": NoArgs,
    "stats": NoArgs,
    "record": NoArgs,
    "home": HomeArgs,
    "zero": ZeroArgs,
    "clear_faults": NoArgs,
    "gains": GainsArgs,
    "stream_begin": NoArgs,
    "stream_end": NoArgs,
    "setpoint": SetpointArgs,
    "ping": NoArgs,
}
SCHEMA: dict[str, tuple[str, ...]] = {c: tuple(f.name for f in fields(a)) for c, a in REQUESTS.items()}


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
    try:
        load(REQUESTS[cmd], args, cmd)
    except ConfigError as exc:
        what = exc.path.removeprefix(cmd).lstrip(".")
        msg = str(exc).removeprefix(f"{exc.path}: ")
        if msg.startswith("unknown key") and what in args:  # an argument, not a key inside one
            allowed = ", ".join(SCHEMA[cmd]) or "none"
            raise IpcError(
                "bad_argument", f"{cmd}: unknown argument {what[:40]!r} (allowed: {allowed})"
            ) from None
        if msg.startswith("missing"):
            raise IpcError("bad_argument", f"{cmd}: missing argument {what!r}") from None
        if msg.startswith("unknown key"):
            raise IpcError("bad_argument", f"{cmd}: {what[:60]}: {msg}") from None
        raise IpcError("bad_argument", f"{cmd}: {what or 'args'}: {msg}") from None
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
    rows = spec["rows"]  # a positive integer, columns 4, 7 or 10: the schema's (BinarySpec)
    if rows > MAX_WAYPOINTS:
        raise IpcError("limit", f"load: {rows} waypoints: at most {MAX_WAYPOINTS} per trajectory")
