"""Telemetry recordings as CSV files: the writer a client records with, and the reader."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.telemetry.ring import COLUMNS, LEGACY_COLUMNS, NCOL, with_ref_meas


class CsvWriter:
    """A telemetry recording as CSV: the header, then rows as they come (a client writes its own file)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._f = self.path.open("w")
        self._f.write(",".join(COLUMNS) + "\n")
        self.rows = 0

    def write(self, rows: Any) -> None:
        rows = np.asarray(rows, dtype=float).reshape(-1, NCOL)
        if len(rows):
            np.savetxt(self._f, rows, delimiter=",", fmt="%.9g")
            self.rows += len(rows)
            self._f.flush()

    def close(self) -> None:
        self._f.close()


def load_recording(path: str | Path) -> dict[str, np.ndarray]:
    """A recording's columns (CSV, or MCAP by its suffix); ValueError naming the file when it is empty or
    not a recording. A recording made before ``q_ref_meas`` existed gets it derived (``with_ref_meas``)."""
    p = Path(path)
    if p.suffix == ".mcap":
        from ndoarm.telemetry.mcapfile import load_mcap

        return load_mcap(p)
    with p.open("rb") as f:
        head = f.read(4096)
    if not head.strip():
        raise ValueError(f"{p}: empty file (no header, no rows): not an ndod telemetry recording")
    header = tuple(head.split(b"\n", 1)[0].decode("utf-8", "replace").strip().split(","))
    if header not in (COLUMNS, LEGACY_COLUMNS):
        raise ValueError(f"{p}: not an ndod telemetry recording (its header is not ndod's columns)")
    data = np.genfromtxt(p, delimiter=",", names=True)
    if data.size == 0:
        raise ValueError(f"{p}: a header and no rows: nothing to plot")
    if data.dtype.names is None or tuple(data.dtype.names) != header:
        raise ValueError(f"{path}: not an ndod telemetry recording (columns differ)")
    return with_ref_meas({name: np.atleast_1d(data[name]) for name in header})


# of a ground truth CSV (sim/server.py TRUTH_COLUMNS); dist: a telemetry recording is not one
TRUTH_NEEDS = ("t", "q1", "q2", "q3", "dist1", "dist2", "dist3")


def load_truth(path: str | Path) -> dict[str, np.ndarray]:
    """A simulated arm's ground truth (``ndo-simarm --ground-truth``, ``ndod --ground-truth``): its columns,
    one row per simulated period; ValueError naming the file when it is not one."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    names = data.dtype.names or ()
    if data.size == 0 or not set(TRUTH_NEEDS) <= set(names):
        raise ValueError(f"{path}: not a simulated arm's ground truth (needs {', '.join(TRUTH_NEEDS)}, rows)")
    return {n: np.atleast_1d(data[n]) for n in names}


def true_angle_at(truth: dict[str, np.ndarray], t: np.ndarray) -> np.ndarray:
    """The true joint angles (n, 3) at times ``t`` on the arm's clock (interpolated between its periods;
    NaN outside the file). The embedded arm in lockstep with replies pacing runs on the loop's t."""
    tt = truth["t"]
    return np.stack([np.interp(t, tt, truth[f"q{j}"], left=np.nan, right=np.nan) for j in (1, 2, 3)], axis=1)
