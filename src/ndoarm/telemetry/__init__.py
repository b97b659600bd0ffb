"""Telemetry: the ring the loop writes, recordings as CSV, and their plots."""

from ndoarm.telemetry.files import CsvWriter, load_recording, load_truth, true_angle_at
from ndoarm.telemetry.plots import plot_recording
from ndoarm.telemetry.ring import COLUMNS, NCOL, Ring

__all__ = [
    "COLUMNS",
    "NCOL",
    "CsvWriter",
    "Ring",
    "load_recording",
    "load_truth",
    "plot_recording",
    "true_angle_at",
]
