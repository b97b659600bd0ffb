"""The calibration on disk (IO edge): ``calibration-<channel>.json`` in the daemon's state directory (the
unit's ``StateDirectory``, $STATE_DIRECTORY; ``--state-dir``). Read once at start; written by the
service process whenever the loop's calibration changes (atomically: a temporary file, then rename);
read through daemon/statefile.py, which refuses what could stop the start (a FIFO, a deep file).
What is reused from it, and where, is daemon/homing.py's decision: never a stop or manual joint's
offset after a power cycle, an absolute joint's as is, a band joint's modulo its encoder period."""

from __future__ import annotations

import dataclasses
import json
import os
import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any

from ndoarm.config import Key
from ndoarm.config import load as load_section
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


def _unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object whose key is given twice is refused (as the YAML loader refuses it)."""
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"{k}: given twice")
        out[k] = v
    return out


@dataclass(frozen=True, slots=True)
class CalJoint:
    name: Annotated[str, Key("the joint's name in the config")]
    offset: Annotated[
        float, Key("the joint angle at the motor's zero that homing found", "rad", -12.5, 12.5)
    ]  # bound: the widest angle an MIT-mode reply carries
    method: Annotated[str | None, Key("the joint's homing method when it was written")] = None
    by: Annotated[str | None, Key("how it was homed (band, stop, manual, absolute)")] = None
    at: Annotated[str | None, Key("when (UTC, ISO 8601)")] = None


@dataclass(frozen=True, slots=True)
class CalibrationFile:
    joints: Annotated[tuple[CalJoint, ...], Key("one entry per joint, in the config's order")]
    written: Annotated[str | None, Key("when the file was written (UTC, ISO 8601)")] = None


def load(path: Path, joint_names: list[str], log: Any) -> list[dict[str, Any]] | None:
    """The stored per-joint calibrations, or None: no file, or a bad one (daemon/statefile.py: not a
    regular file in the state directory, too large or too deep; not JSON; not for this arm), which is
    logged and set aside as ``<name>.bad-<UTC date-time>``: ndod starts uncalibrated."""
    try:
        text = read_state_file(path, path.parent)
        if text is None:
            return None
        cal = load_section(CalibrationFile, json.loads(text, object_pairs_hook=_unique), path.name)
        names = [j.name for j in cal.joints]
        if names != joint_names:
            raise ValueError(f"its joints {names} are not this config's {joint_names}")
    except (ValueError, RecursionError) as exc:  # StateFileError, ConfigError and JSON's are ValueErrors
        set_aside(path, log, "calibration_set_aside", f"{type(exc).__name__}: {exc}")
        return None
    joints = [dataclasses.asdict(j) for j in cal.joints]
    log.info("calibration_loaded", path=str(path), written=cal.written, joints=joints)
    return [{"by": j.by or "", "offset": j.offset, "at": j.at or ""} for j in cal.joints]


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
