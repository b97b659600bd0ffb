"""Telemetry rows on the control socket's ``record`` stream: float64, little-endian, base64 (exact, and
~50x cheaper than JSON numbers). Pure."""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

from ndoarm.telemetry.ring import NCOL

ENCODING = "base64 <f8 rows"


def encode_rows(rows: np.ndarray, lost: int) -> dict[str, Any]:
    return {"n": len(rows), "rows_b64": base64.b64encode(rows.astype("<f8").tobytes()).decode(), "lost": lost}


def decode_rows(item: dict[str, Any]) -> np.ndarray:
    """The rows of one stream item (NCOL columns)."""
    raw = base64.b64decode(item["rows_b64"])
    return np.frombuffer(raw, dtype="<f8").reshape(int(item["n"]), NCOL)
