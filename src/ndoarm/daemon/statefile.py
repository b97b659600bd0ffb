"""Reading ndod's state files (IO edge): the calibration and the saved gains in the state directory.

What ndod reads at start must not stop it: a regular file only (no FIFO, device, socket or directory;
a symlink only to a file inside the state directory), opened with O_NOFOLLOW | O_NONBLOCK and checked
with fstat before a byte is read (so a FIFO cannot block the start), at most ``MAX_BYTES``, UTF-8, and
nested at most ``MAX_DEPTH`` brackets deep before any parser sees it (json and PyYAML recurse per
level: 100,000 ``[`` were a RecursionError). A file that fails is reported and set aside
(``set_aside``: renamed to ``<name>.bad-<UTC date-time>``) by its reader, daemon/calstore.py and
daemon/gains.py, which then start without it."""

from __future__ import annotations

import os
import stat
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

MAX_BYTES = 64 * 1024  # CHOSEN: a calibration is ~0.5 KiB, a gains file ~1.5 KiB; 40x headroom
MAX_DEPTH = 32  # CHOSEN: brackets / braces nested; the files ndod writes nest 3 deep

_KINDS = (
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISDIR, "a directory"),
)


class StateFileError(ValueError):
    """The file cannot be used; the message says why."""


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def nesting_depth(text: str) -> int:
    """The deepest nesting of [ ] and { } outside double-quoted strings (JSON's; YAML's flow style)."""
    depth = deepest = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth = max(0, depth - 1)
    return deepest


def read(path: Path, state_dir: Path) -> str | None:
    """The file's text, None when there is none; StateFileError saying what is wrong otherwise."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise StateFileError(f"cannot stat it: {exc.strerror}") from None
    target = path
    if stat.S_ISLNK(st.st_mode):
        real = Path(os.path.realpath(path))
        base = Path(os.path.realpath(state_dir))
        if not real.is_relative_to(base):
            raise StateFileError(f"a symlink to {real}, outside the state directory {base}")
        target = real
    elif not stat.S_ISREG(st.st_mode):  # refused before it is opened: opening a device can act
        raise StateFileError(f"not a regular file ({_kind(st.st_mode)})")
    try:
        fd = os.open(target, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise StateFileError(f"cannot open {target}: {exc.strerror}") from None
    try:
        fst = os.fstat(fd)  # what was opened, not what the name pointed to a moment before
        if not stat.S_ISREG(fst.st_mode):
            raise StateFileError(f"not a regular file ({_kind(fst.st_mode)})")
        if fst.st_size > MAX_BYTES:
            raise StateFileError(f"larger than {MAX_BYTES} bytes ({fst.st_size})")
        chunks: list[bytes] = []
        n = 0
        while n <= MAX_BYTES:  # the size can change after fstat: read at most one byte beyond the bound
            b = os.read(fd, MAX_BYTES + 1 - n)
            if not b:
                break
            chunks.append(b)
            n += len(b)
    except OSError as exc:
        raise StateFileError(f"cannot read it: {exc.strerror}") from None
    finally:
        os.close(fd)
    if n > MAX_BYTES:
        raise StateFileError(f"larger than {MAX_BYTES} bytes")
    try:
        text = b"".join(chunks).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise StateFileError(f"not UTF-8 text (byte {exc.start})") from None
    if nesting_depth(text) > MAX_DEPTH:
        raise StateFileError(f"nested more than {MAX_DEPTH} deep")
    return text


def set_aside(path: Path, log: Any, event: str, error: str) -> Path | None:
    """Rename the bad file to ``<name>.bad-<UTC date-time>`` (a symlink itself, not its target) and log
    ``event`` as a warning naming the file, what was wrong and where it went; None if it could not be
    moved (logged too: ndod starts without it either way, and the next save replaces it)."""
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    dest = path.with_name(f"{path.name}.bad-{stamp}")
    n = 1
    while os.path.lexists(dest):
        n += 1
        dest = path.with_name(f"{path.name}.bad-{stamp}-{n}")
    try:
        os.rename(path, dest)
    except OSError as exc:
        log.warning(event, path=str(path), error=error, moved_to=None, not_moved=exc.strerror)
        return None
    log.warning(event, path=str(path), error=error, moved_to=str(dest))
    return dest
