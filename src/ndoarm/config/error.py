"""The config's error, light to import (ndoctl catches it before it knows whether it reads a config)."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration value is missing or wrong. The message starts with the key path."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.path = path
        self.line: int | None = None  # where the YAML parser found it, when it did
        self.column: int | None = None
