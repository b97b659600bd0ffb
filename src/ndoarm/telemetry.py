"""Telemetry: a preallocated ring buffer of per-cycle records (written by the loop, one row per cycle, no
allocation; shared with the service process), the CSV writer a client records with, and the plots of a
recording."""

from __future__ import annotations

import mmap
from pathlib import Path
from typing import Any

import numpy as np

COLUMNS = (
    "k",
    "t",
    "state",
    "lateness_us",
    "compute_us",
    *(f"q{i}" for i in (1, 2, 3)),
    *(f"qd{i}" for i in (1, 2, 3)),
    *(f"q_ref{i}" for i in (1, 2, 3)),
    *(f"qd_ref{i}" for i in (1, 2, 3)),
    *(f"tau{i}" for i in (1, 2, 3)),
    *(f"dhat{i}" for i in (1, 2, 3)),
    *(f"s{i}" for i in (1, 2, 3)),
)
NCOL = len(COLUMNS)


class Ring:
    """``push`` writes row ``count % size``; readers copy rows [a, b) by absolute index. A reader that
    falls more than ``size`` rows behind loses the oldest ones and is told how many.

    ``shared=True`` places the rows and the count in an anonymous shared mapping, so a process forked
    after it was made (ndod's service process) reads what the loop writes without costing the loop
    anything. The writer stores the row, then the count; a reader copies rows below the count it read,
    skipping the few oldest that the writer may be overwriting meanwhile."""

    MARGIN = 64  # rows a cross-process reader leaves to the writer at the old end

    def __init__(self, size: int = 1 << 16, *, shared: bool = False) -> None:
        self.size = size
        if shared:
            self._map = mmap.mmap(-1, 8 * (size * NCOL + 1))
            flat = np.frombuffer(self._map, dtype=np.float64)
            self._count = flat[:1].view(np.int64)
            self.buf = flat[1:].reshape(size, NCOL)
        else:
            self._count = np.zeros(1, dtype=np.int64)
            self.buf = np.zeros((size, NCOL))

    @property
    def count(self) -> int:
        return int(self._count[0])

    def push(self, row: tuple[float, ...]) -> None:
        c = int(self._count[0])
        self.buf[c % self.size] = row
        self._count[0] = c + 1

    def read(self, start: int) -> tuple[np.ndarray, int, int]:
        """Rows from absolute index ``start`` to now: (rows, next start, rows lost)."""
        end = self.count
        lost = 0
        if end - start > self.size - self.MARGIN:
            lost = max(0, end - start - self.size + self.MARGIN)
            start = end - self.size + self.MARGIN if lost else start
        idx = np.arange(start, end) % self.size
        return self.buf[idx].copy(), end, lost

    def last(self, n: int) -> np.ndarray:
        return self.read(max(0, self.count - min(n, self.size - self.MARGIN)))[0]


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
    data = np.genfromtxt(path, delimiter=",", names=True)
    if data.dtype.names is None or tuple(data.dtype.names) != COLUMNS:
        raise ValueError(f"{path}: not an ndod telemetry recording (columns differ)")
    return {name: np.atleast_1d(data[name]) for name in COLUMNS}


def plot_recording(path: str | Path, out_dir: str | Path) -> list[Path]:
    """PNGs of a recording: tracking, error, torque, disturbance estimate, timing histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = load_recording(path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = d["t"]
    written = []

    def fig3(name: str, title: str, series: Any, ylabel: str) -> None:
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for j in range(3):
            for label, y, style in series(j):
                axes[j].plot(t, y, style, lw=0.8, label=label)
            axes[j].set_ylabel(f"joint {j + 1} {ylabel}")
        axes[0].legend(loc="upper right", fontsize=7)
        axes[0].set_title(title)
        axes[-1].set_xlabel("t (s)")
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=100)
        plt.close(fig)
        written.append(p)

    fig3(
        "tracking.png",
        "position tracking",
        lambda j: [("q_ref", d[f"q_ref{j + 1}"], "k:"), ("q", d[f"q{j + 1}"], "-")],
        "(rad)",
    )
    fig3(
        "error.png",
        "tracking error q - q_ref",
        lambda j: [("e", d[f"q{j + 1}"] - d[f"q_ref{j + 1}"], "-")],
        "(rad)",
    )
    fig3("torque.png", "commanded torque", lambda j: [("tau", d[f"tau{j + 1}"], "-")], "(N m)")
    fig3(
        "disturbance.png",
        "disturbance estimate D_hat",
        lambda j: [("D_hat", d[f"dhat{j + 1}"], "-")],
        "(N m)",
    )
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key in zip(axes, ("lateness_us", "compute_us"), strict=True):
        x = d[key][np.isfinite(d[key])]
        ax.hist(x, bins=100, log=True)
        ax.set_xlabel(key.replace("_us", " (us)"))
        ax.set_title(f"{key}: median {np.median(x) if x.size else float('nan'):.1f} us")
    fig.tight_layout()
    p = out / "timing.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    written.append(p)
    return written
