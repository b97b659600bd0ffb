"""Errors every layer may raise and the CLI catches, in a module that imports nothing heavy
(docs/architecture.md, "ndoctl's start-up: what a verb imports")."""

from __future__ import annotations


class TrajectoryError(ValueError):
    """A trajectory that must not be run; the message names the row / time and joint. ``t``: the time
    (s from the start) of a sample that failed validation, to find the waypoint row it came from."""

    def __init__(self, message: str, t: float | None = None) -> None:
        super().__init__(message)
        self.t = t
