"""Waypoint files (CSV with columns t,q1,q2,q3[,qd1..3[,qdd1..3]], or YAML ``points:``) read by the
caller (ndoctl reads its user's files; the daemon opens none a client names), and the checks every
waypoint set passes, with errors that name the row and the joint."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ndoarm.trajectory.sources import TrajectoryError, Waypoints

MAX_FILE_BYTES = 64 << 20  # a waypoint file larger than this is refused before it is read (CHOSEN)


def _text(path: Path) -> str:
    """The file as text (a UTF-8 byte-order mark, as spreadsheets write, is dropped); a binary file or
    one that cannot be read is a TrajectoryError naming why."""
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise TrajectoryError(f"{path}: {size} bytes, more than {MAX_FILE_BYTES} (not a waypoint file?)")
        with path.open("rb") as f:
            raw = f.read()
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TrajectoryError(
            f"{path}: not a text file (byte {exc.start} is not UTF-8): expected CSV or YAML waypoints"
        ) from None
    if "\0" in text:
        raise TrajectoryError(f"{path}: not a text file (it contains NUL bytes): expected CSV or YAML")
    return text


def _read_csv(path: Path) -> Waypoints:
    import csv
    import io

    rows = list(csv.reader(io.StringIO(_text(path), newline="")))
    if not rows:
        raise TrajectoryError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    need = ["t", "q1", "q2", "q3"]
    if header[:4] != need:
        raise TrajectoryError(f"{path}: header must start with t,q1,q2,q3, got {','.join(header)}")
    allowed = [*need, "qd1", "qd2", "qd3", "qdd1", "qdd2", "qdd3"]
    if header not in (allowed[:4], allowed[:7], allowed):
        raise TrajectoryError(
            f"{path}: columns must be t,q1..q3 [,qd1..qd3 [,qdd1..qdd3]], got {','.join(header)}"
        )
    data = []
    for i, row in enumerate(rows[1:], start=1):
        if len(row) != len(header):
            raise TrajectoryError(f"{path}: row {i}: {len(row)} values, expected {len(header)}")
        try:
            data.append([float(x) for x in row])
        except ValueError:
            raise TrajectoryError(f"{path}: row {i}: not a number in {row}") from None
    a = np.array(data, dtype=float).reshape(-1, len(header))
    return Waypoints(
        a[:, 0],
        a[:, 1:4],
        a[:, 4:7] if len(header) >= 7 else None,
        a[:, 7:10] if len(header) == 10 else None,
    )


def _read_yaml(path: Path) -> Waypoints:
    import yaml

    from ndoarm.config import parse_yaml

    try:
        d = parse_yaml(_text(path))
    except yaml.YAMLError as exc:
        raise TrajectoryError(f"{path}: not valid YAML: {exc}") from None
    pts = d.get("points") if isinstance(d, dict) else None
    if not isinstance(pts, list) or not pts:
        raise TrajectoryError(f"{path}: expected a mapping with a non-empty list 'points'")
    t, q, qd, qdd = [], [], [], []
    for i, p in enumerate(pts):
        if not isinstance(p, dict) or "t" not in p or "q" not in p:
            raise TrajectoryError(f"{path}: points[{i}]: expected {{t: ..., q: [3 numbers]}}")
        try:
            t.append(float(p["t"]))
            vals = [np.asarray(p[k], dtype=float) if k in p else None for k in ("q", "qd", "qdd")]
        except (TypeError, ValueError):
            raise TrajectoryError(f"{path}: points[{i}]: not a number") from None
        for k, v in zip(("q", "qd", "qdd"), vals, strict=True):
            if v is not None and v.shape != (3,):
                raise TrajectoryError(f"{path}: points[{i}].{k}: expected 3 numbers")
        q.append(vals[0])
        qd.append(vals[1])
        qdd.append(vals[2])

    def stack(xs: list, key: str) -> np.ndarray | None:
        if all(x is None for x in xs):
            return None
        if any(x is None for x in xs):
            raise TrajectoryError(f"{path}: '{key}' given for some points only")
        return np.array(xs)

    return Waypoints(np.array(t), np.array(q), stack(qd, "qd"), stack(qdd, "qdd"))


def load_waypoints(path: str | Path) -> Waypoints:
    p = Path(path)
    if not p.exists():
        raise TrajectoryError(f"{p}: no such file")
    wp = _read_yaml(p) if p.suffix in (".yaml", ".yml") else _read_csv(p)
    check_waypoints(wp, str(p))
    return wp


def check_waypoints(wp: Waypoints, where: str = "trajectory") -> None:
    n = len(wp.t)
    if n < 2:
        raise TrajectoryError(f"{where}: needs at least 2 points, got {n}")
    for name, arr in (("t", wp.t[:, None]), ("q", wp.q), ("qd", wp.qd), ("qdd", wp.qdd)):
        if arr is None:
            continue
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            row, j = bad[0]
            what = "time" if name == "t" else f"{name} joint {j + 1}"
            raise TrajectoryError(f"{where}: row {row + 1}: {what} is not finite ({arr[row, j]})")
    dt = np.diff(wp.t)
    if (dt <= 0).any():
        i = int(np.argmax(dt <= 0)) + 1
        raise TrajectoryError(
            f"{where}: row {i + 1}: time {wp.t[i]:g} is not after row {i}'s {wp.t[i - 1]:g}"
        )
