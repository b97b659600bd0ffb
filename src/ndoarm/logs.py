"""Structured logs (structlog): JSON lines under systemd or when stderr is not a terminal, readable
console lines in a terminal."""

from __future__ import annotations

import logging
import os
import sys

import structlog


def setup(level: str = "info", json: bool | None = None) -> structlog.stdlib.BoundLogger:
    if json is None:
        json = (
            bool(os.environ.get("JOURNAL_STREAM") or os.environ.get("INVOCATION_ID"))
            or not sys.stderr.isatty()
        )
    renderer = structlog.processors.JSONRenderer() if json else structlog.dev.ConsoleRenderer(colors=False)
    structlog.configure(
        processors=[
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.format_exc_info,
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(logging.getLevelName(level.upper())),
        # one write per line (message and newline together): PrintLogger writes them apart, and a line of
        # another process sharing the stream (ndod and its service) can land in between
        logger_factory=structlog.WriteLoggerFactory(file=sys.stderr),
        cache_logger_on_first_use=False,
    )
    return structlog.get_logger()
