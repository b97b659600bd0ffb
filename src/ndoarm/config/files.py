"""The config files: YAML (a key given twice refused, YAML 1.2's floats), ``extends:`` (a shipped name or
a path, merged under the file), the shipped configs, and where each key is (``located``: file, line,
column) for the errors. What the keys may be is the schema's (config/schema.py; the whole file's:
ndoarm/schema.py); every error is a ConfigError whose message starts with the key's path, e.g.
``controller.reaching.k2[1]: expected a number >= 0, got 'abc'``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from ndoarm.config.error import ConfigError

Vec3 = tuple[float, float, float]


class DuplicateKey(yaml.YAMLError):
    """A mapping gives one key twice: YAML would keep the last without a word."""


class _UniqueKeyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """The safe loader (libyaml's parser where PyYAML has it: ~10x faster than the Python one), with a
    key given twice refused and YAML 1.2's floats."""


def _unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        line = key_node.start_mark.line + 1
        if key != "<<" and key in seen:
            raise DuplicateKey(f"{key}: given twice (lines {seen[key]} and {line})")
        seen[key] = line
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)
# YAML 1.2's floats too: PyYAML (YAML 1.1) reads 1e9 and 1.0e9 as strings, which would be refused as
# "not a number"; a dot or an exponent with its sign was never needed to mean a number
_UniqueKeyLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(
        r"^[-+]?(?:[0-9]+[eE][-+]?[0-9]+|[0-9]*\.[0-9]+(?:[eE][-+]?[0-9]+)?|[0-9]+\.(?:[eE][-+]?[0-9]+)?)$"
    ),
    list("-+0123456789."),
)


def parse_yaml(text: str) -> Any:
    """yaml.safe_load that refuses a key given twice in one mapping (DuplicateKey, a yaml.YAMLError)."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader: no arbitrary objects


# --- generic helpers ------------------------------------------------------------------------------


def deep_merge(base: Any, over: Any) -> Any:
    """``over`` on top of ``base``: mappings merge key by key, anything else replaces."""
    if not isinstance(base, dict) or not isinstance(over, dict):
        return over
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(base[k], v) if k in base else v
    return out


def flatten(d: Mapping[str, Any], pre: str = "") -> dict[str, Any]:
    """{"a": {"b": 1}} -> {"a.b": 1}: a section's keys as the dotted paths errors and ``gains`` use."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{pre}{k}."))
        else:
            out[f"{pre}{k}"] = v
    return out


# every section a config file may have, and who owns its schema (a misspelt one must not be ignored;
# tests/test_config_schema.py keeps this list the schema's)
SECTIONS = (
    "arm",  # control/params.py
    "model_error",  # control/params.py
    "controller",  # control/gains.py
    "continuous_overrides",  # offline/scenario.py
    "scenario",  # offline/scenario.py
    "joints",  # motor/joints.py
    "bus",  # sim/config.py
    "sim",  # sim/config.py
    "timing",  # daemon/timing.py
    "safety",  # daemon/safety.py
    "telemetry",  # daemon/config.py
    "trajectories",  # daemon/config.py
    "ipc",  # ipc/__init__.py
    "homing",  # daemon/homing_config.py
    "streaming",  # daemon/streaming.py
    "note",  # free text
)


Where = dict[tuple[str | int, ...], tuple[str, int, int]]  # a key's path -> (file, line, column)


def positions(text: str, name: str) -> Where:
    """Where each key and item of a YAML text is (1-based line and column): a key's own position, an
    item's start. Empty when the text is not YAML (the loader says why)."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return {}
    out: Where = {}

    def walk(node: yaml.Node, path: tuple[str | int, ...]) -> None:
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                sub = (*path, k.value)
                out[sub] = (name, k.start_mark.line + 1, k.start_mark.column + 1)
                walk(v, sub)
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                sub = (*path, i)
                out[sub] = (name, v.start_mark.line + 1, v.start_mark.column + 1)
                walk(v, sub)

    if root is not None:
        walk(root, ())
    return out


def located(path: str | Path, _depth: int = 0) -> Where:
    """``positions`` of a config file and the files it extends, the file's own winning (as its keys do)."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError:
        return {}
    own = positions(text, str(p))
    try:
        base = (parse_yaml(text) or {}).get("extends")
    except (yaml.YAMLError, AttributeError):
        base = None
    if not isinstance(base, str) or _depth > 4:
        return own
    rel = p.parent / base
    try:
        target = rel if rel.suffix in (".yaml", ".yml") and rel.exists() else resolve_config(base)
    except ConfigError:
        return own
    return {**located(target, _depth + 1), **own}


def read_yaml(path: Path) -> Any:
    """One YAML file as it is (no ``extends``); ConfigError naming the file when it cannot be read, is not
    YAML or gives a key twice."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(str(path), f"cannot read config file ({exc.strerror})") from exc
    try:
        return parse_yaml(text)
    except DuplicateKey as exc:
        raise ConfigError(str(path), str(exc)) from None
    except yaml.YAMLError as exc:
        raise ConfigError(str(path), f"not valid YAML: {exc}") from exc


def load_yaml(path: str | Path, _depth: int = 0) -> dict[str, Any]:
    """A YAML config as a dict. ``extends: NAME_OR_PATH`` (a shipped config name, or a path relative to
    this file) loads that config first and merges this one on top of it. A top-level key that is not
    one of SECTIONS is an error naming it."""
    p = Path(path)
    data = read_yaml(p)
    if not isinstance(data, dict):
        raise ConfigError(str(p), f"expected a mapping at the top level, got {type(data).__name__}")
    base = data.pop("extends", None)
    unknown = sorted(str(k) for k in data if k not in SECTIONS)
    if unknown:
        raise ConfigError(
            f"{p}: {unknown[0]}", f"unknown top-level key (allowed: extends, {', '.join(sorted(SECTIONS))})"
        )
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(f"{p}: extends", f"expected a config name or path, got {base!r}")
        if _depth > 4:
            raise ConfigError(f"{p}: extends", "more than 5 levels of extends (a cycle?)")
        rel = p.parent / base
        target = rel if rel.suffix in (".yaml", ".yml") and rel.exists() else resolve_config(base)
        data = deep_merge(load_yaml(target, _depth + 1), data)
    return data


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped inside the package (``ndoarm/data/NAME.yaml``)."""
    ref = resources.files("ndoarm").joinpath("data", f"{name}.yaml")
    return Path(str(ref))


def resolve_config(name_or_path: str) -> Path:
    """A path to an existing YAML file, or the name of a shipped config (paper-sim, platform)."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    b = builtin_config_path(name_or_path)
    if not b.exists():
        raise ConfigError(name_or_path, "neither a config file nor a shipped config name")
    return b
