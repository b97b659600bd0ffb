"""The configuration: YAML files with ``extends:`` (config/files.py) checked against one schema, whose
sections are frozen dataclasses owned by the modules that use them, each key's description, unit and
bounds on its field (config/schema.py); the whole file's schema is ndoarm/schema.py."""

from ndoarm.config.files import (
    SECTIONS,
    ConfigError,
    DuplicateKey,
    builtin_config_path,
    deep_merge,
    flatten,
    load_yaml,
    parse_yaml,
    read_yaml,
    resolve_config,
)
from ndoarm.config.schema import JOINTS, FieldError, Key, Pair, Vec3, errors, load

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
    "errors",
    "flatten",
    "load",
    "load_yaml",
    "parse_yaml",
    "read_yaml",
    "resolve_config",
]
