"""Telemetry: the ring the loop writes, recordings as CSV, and their plots."""

from ndoarm.telemetry.files import CsvWriter, load_recording
from ndoarm.telemetry.plots import plot_recording
from ndoarm.telemetry.ring import COLUMNS, NCOL, Ring

__all__ = ["COLUMNS", "NCOL", "CsvWriter", "Ring", "load_recording", "plot_recording"]
