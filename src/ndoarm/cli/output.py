"""ndoctl's output: exit codes, the daemon's error codes mapped to them, plain lines to stdout / stderr."""

from __future__ import annotations

import math
import sys
from typing import Any

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_NO_DAEMON = 3
EXIT_PERMISSION = 4

_EXIT_FOR_CODE = {
    "bad_request": EXIT_USAGE,
    "bad_argument": EXIT_USAGE,
    "bad_json": EXIT_USAGE,
    "unknown_command": EXIT_USAGE,
    "too_long": EXIT_USAGE,
    "invalid_trajectory": EXIT_USAGE,
    "unknown_trajectory": EXIT_USAGE,
    "no_daemon": EXIT_NO_DAEMON,
    "timeout": EXIT_NO_DAEMON,
    "not_running": EXIT_NO_DAEMON,
    "permission_denied": EXIT_PERMISSION,
    "untrusted_server": EXIT_PERMISSION,
    "unsafe_dir": EXIT_PERMISSION,
    "limit": EXIT_USAGE,
    "exists": EXIT_USAGE,
}


def _out(s: str = "") -> None:
    sys.stdout.write(s + "\n")


def _err(s: str) -> None:
    sys.stderr.write(s + "\n")


def _f(x: Any, fmt: str) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        width = "".join(ch for ch in fmt.split(".")[0] if ch.isdigit())
        return format("-", f">{width}" if width else "")
    return format(x, fmt)
