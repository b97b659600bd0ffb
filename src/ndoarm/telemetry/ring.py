"""The telemetry ring: a preallocated buffer of per-cycle records, written by the loop (one row per cycle,
no allocation), shareable with a process forked after it was made."""

from __future__ import annotations

import mmap
import struct

import numpy as np

# One row per cycle k (docs/client.md "Telemetry columns"). q, qd are the replies read in cycle k: they
# answer cycle k-1's command, the arm at t_{k-1}. q_ref, qd_ref are cycle k's reference (at t_k, the one
# its torque tracks); q_ref_meas is the reference of the instant each joint's q measured, when the command
# its reply answers was sent (k-1's for a fresh reply, k-1-age's for an older one, when every cycle ran on
# time; NaN where no reference was in force then): the tracking error is q - q_ref_meas (q - q_ref
# is dominated by T qd_ref). Appended last: older indices stay.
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
    *(f"q_ref_meas{i}" for i in (1, 2, 3)),
)
LEGACY_COLUMNS = COLUMNS[:-3]  # recordings made before q_ref_meas (issue 25): read with it derived
MEANING = {  # the columns whose instant matters (the MCAP schema carries these as descriptions)
    **{
        f"q{i}": "rad, the reply read this cycle: the joint angle at t - T (the previous command)"
        for i in (1, 2, 3)
    },
    **{f"q_ref{i}": "rad, this cycle's reference (at t), the one its torque tracks" for i in (1, 2, 3)},
    **{
        f"q_ref_meas{i}": "rad, the reference of the instant q measured (when its reply's command was sent:"
        " cycle k-1's for a fresh one; NaN if none was in force): the tracking error is q - q_ref_meas"
        for i in (1, 2, 3)
    },
}
NCOL = len(COLUMNS)


def with_ref_meas(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The columns in COLUMNS' order; ``q_ref_meas`` of a recording without it is what the loop writes
    there, the previous cycle's ``q_ref``: the previous row's where it is cycle k-1, else NaN."""
    if "q_ref_meas1" not in d:
        k = d["k"]
        follows = np.concatenate([[False], np.diff(k) == 1])
        for j in (1, 2, 3):
            prev = np.concatenate([[np.nan], d[f"q_ref{j}"][:-1]])
            d[f"q_ref_meas{j}"] = np.where(follows, prev, np.nan)
    return {c: d[c] for c in COLUMNS}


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
        # the writer's side, packed straight into the buffers (a numpy row assignment costs the loop
        # 3x as much): its own count, and the shared one that readers see, written after the row
        self._n = 0
        self._count_mv = memoryview(self._count)
        self._buf_mv = memoryview(self.buf).cast("B")
        self._pack = struct.Struct(f"={NCOL}d").pack_into
        self._row_bytes = 8 * NCOL

    @property
    def count(self) -> int:
        return int(self._count[0])

    def push(self, row: tuple[float, ...]) -> None:
        c = self._n
        self._pack(self._buf_mv, (c % self.size) * self._row_bytes, *row)
        self._n = c + 1
        self._count_mv[0] = c + 1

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
