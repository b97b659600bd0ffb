"""The telemetry ring: a preallocated buffer of per-cycle records, written by the loop (one row per cycle,
no allocation), shareable with a process forked after it was made."""

from __future__ import annotations

import mmap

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
