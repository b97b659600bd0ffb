"""The one error type of the daemon's layers: a request refused, with a short machine-readable ``code``
(the control socket's error codes) and a message that says what was wrong."""

from __future__ import annotations


class RequestError(Exception):
    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
