"""The calibration on disk (IO edge): ``calibration-<channel>.json`` in the daemon's state directory (the
unit's ``StateDirectory``, $STATE_DIRECTORY; ``--state-dir``). Read once at start; written by the
service process whenever the loop's calibration changes (atomically: a temporary file, then rename);
read through daemon/statefile.py, which refuses what could stop the start (a FIFO, a deep file).
What is reused from it, and where, is daemon/homing.py's decision: never a stop or manual joint's
offset after a power cycle, an absolute joint's as is, a band joint's modulo its encoder period."""

from __future__ import annotations

import json
import math
import os
import threading
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ndoarm.daemon.statefile import read as read_state_file
from ndoarm.daemon.statefile import set_aside

PERSIST_POLL_S = 0.5  # how often the service process looks for a new calibration (CHOSEN)


def state_dir(arg: str | None) -> Path | None:
    """--state-dir, else systemd's $STATE_DIRECTORY (its first entry), else None (not persisted)."""
    if arg:
        return Path(arg)
    env = os.environ.get("STATE_DIRECTORY")
    return Path(env.split(":")[0]) if env else None


def calibration_path(d: Path, channel: str) -> Path:
    return d / f"calibration-{channel}.json"


def load(path: Path, joint_names: list[str], log: Any) -> list[dict[str, Any]] | None:
    """The stored per-joint calibrations, or None: no file, or a bad one (daemon/statefile.py: not a
    regular file in the state directory, too large or too deep; not JSON; not for this arm), which is
    logged and set aside as ``<name>.bad-<UTC date-time>``: ndod starts uncalibrated."""
    try:
        text = read_state_file(path, path.parent)
        if text is None:
            return None
        data = json.loads(text)
        joints = data["joints"]
        if [j["name"] for j in joints] != joint_names:
            raise ValueError(f"its joints {[j['name'] for j in joints]} are not this config's {joint_names}")
        for j in joints:
            if not isinstance(j["offset"], int | float) or not math.isfinite(j["offset"]):
                raise ValueError(f"joint {j['name']}: offset {j['offset']!r} is not a finite number")
            if not isinstance(j.get("by", ""), str):
                raise ValueError(f"joint {j['name']}: 'by' is not a string")
    except (ValueError, KeyError, TypeError, RecursionError) as exc:  # StateFileError is a ValueError
        set_aside(path, log, "calibration_set_aside", f"{type(exc).__name__}: {exc}")
        return None
    log.info("calibration_loaded", path=str(path), written=data.get("written"), joints=joints)
    return [{"by": j.get("by", ""), "offset": float(j["offset"]), "at": j.get("at", "")} for j in joints]


def save(path: Path, status: dict[str, Any]) -> None:
    joints = [
        {"name": j["name"], "method": j["homing_method"], "by": j["homing_by"], "offset": j["homing_offset"],
         "at": j["homing_at"]}
        for j in status["joints"]
    ]  # fmt: skip
    data = {"written": datetime.now(UTC).isoformat(timespec="seconds"), "joints": joints}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(tmp, path)


def persist_forever(snapshot: Any, path: Path, log: Any, stop: threading.Event) -> None:
    """The service process's thread: write the calibration each time the loop reports a new version
    with a joint calibrated by band, stop or manual (absolute joints need nothing stored)."""
    seen = None
    while not stop.wait(PERSIST_POLL_S):
        try:
            st = snapshot()
        except Exception:  # the loop is gone or busy: the next poll will tell
            continue
        v = st["homing"]["version"]
        if v == seen:
            continue
        seen = v
        if not any(j["homing_by"] in ("band", "stop", "manual") for j in st["joints"]):
            continue
        try:
            save(path, st)
            log.info("calibration_saved", path=str(path), version=v)
        except OSError as exc:
            log.warning("calibration_not_saved", path=str(path), error=str(exc))
