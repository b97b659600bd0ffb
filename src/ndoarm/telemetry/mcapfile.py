"""Telemetry recordings as MCAP (opened by Foxglove and PlotJuggler alike): one channel
``/ndod/telemetry``, JSON messages with a JSON schema of the loop's columns, one per loop cycle, stamped
with the cycle's time (``t``, s since the loop started; ``wall`` the recorder's clock when it arrived).
The same interface as CsvWriter; ``load_mcap`` reads one back as columns."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.telemetry.ring import COLUMNS, LEGACY_COLUMNS, MEANING, NCOL, with_ref_meas

TOPIC = "/ndod/telemetry"
SCHEMA = {
    "title": "ndod telemetry row",
    "type": "object",
    "properties": {
        c: {"type": "number", **({"description": MEANING[c]} if c in MEANING else {})} for c in COLUMNS
    },
}


class McapWriter:
    def __init__(self, path: str | Path) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self._f = self.path.open("wb")
        self._w = Writer(self._f)
        self._w.start(profile="", library="ndoarm")
        sid = self._w.register_schema("ndod.Telemetry", "jsonschema", json.dumps(SCHEMA).encode())
        self._ch = self._w.register_channel(TOPIC, "json", sid)
        self.rows = 0
        self._t0 = time.time_ns()

    def write(self, rows: Any) -> None:
        rows = np.asarray(rows, dtype=float).reshape(-1, NCOL)
        wall = time.time_ns()
        for r in rows:
            t_ns = self._t0 + int(r[1] * 1e9)  # the cycle's time on the recording's own axis
            msg = json.dumps(dict(zip(COLUMNS, r.tolist(), strict=True)), allow_nan=True).encode()
            self._w.add_message(
                self._ch, log_time=t_ns, data=msg, publish_time=wall, sequence=int(r[0]) & 0xFFFFFFFF
            )
        self.rows += len(rows)

    def close(self) -> None:
        self._w.finish()
        self._f.close()


def load_mcap(path: str | Path) -> dict[str, np.ndarray]:
    from mcap.reader import make_reader

    rows = []
    cols = COLUMNS
    with Path(path).open("rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=[TOPIC]):
            if channel.message_encoding != "json":
                raise ValueError(f"{path}: {TOPIC} is not JSON-encoded")
            d = json.loads(message.data)
            if not rows and "q_ref_meas1" not in d:
                cols = LEGACY_COLUMNS  # recorded before q_ref_meas: derived below
            rows.append([d[c] for c in cols])
    if not rows:
        raise ValueError(f"{path}: no {TOPIC} messages: not an ndod telemetry recording")
    a = np.array(rows, dtype=float)
    return with_ref_meas({c: a[:, i] for i, c in enumerate(cols)})
