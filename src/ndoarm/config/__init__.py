"""The configuration: YAML files with ``extends:`` (config/files.py) checked against one schema, whose
sections are frozen dataclasses owned by the modules that use them, each key's description, unit and
bounds on its field (config/schema.py); the whole file's schema is ndoarm/schema.py."""

from typing import Any

from ndoarm.config.error import ConfigError

# the rest is imported when first used (PEP 562): ``except ConfigError`` costs no YAML and no msgspec
_FILES = ("SECTIONS", "DuplicateKey", "builtin_config_path", "deep_merge", "flatten", "load_yaml")
_FILES += ("parse_yaml", "read_yaml", "resolve_config", "dump_yaml")
_SCHEMA = ("JOINTS", "FieldError", "Key", "Pair", "Vec3", "errors", "load")
_LAZY = {**dict.fromkeys(_FILES, "ndoarm.config.files"), **dict.fromkeys(_SCHEMA, "ndoarm.config.schema")}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module 'ndoarm.config' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


__all__ = [
    "JOINTS",
    "SECTIONS",
    "ConfigError",
    "DuplicateKey",
    "FieldError",
    "Key",
    "Pair",
    "Vec3",
    "builtin_config_path",
    "deep_merge",
    "dump_yaml",
    "errors",
    "flatten",
    "load",
    "load_yaml",
    "parse_yaml",
    "read_yaml",
    "resolve_config",
]
