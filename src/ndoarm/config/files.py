"""The config file loader (YAML, ``extends:``, shipped names, paths) and the helpers every section's
parser uses. Every error names the key path, the bad value and what was expected, e.g.
``controller.reaching.k2[1]: expected a number >= 0, got 'abc'``.

Each section is parsed next to the dataclass it fills: ``arm`` and ``model_error`` in control/params.py,
``controller`` in control/gains.py, ``joints`` in motor/joints.py, ``bus`` and ``sim`` in sim/config.py,
``safety`` in daemon/safety.py, ``timing`` in daemon/timing.py, ``scenario`` in offline/scenario.py,
the daemon's file in daemon/config.py.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

Vec3 = tuple[float, float, float]


class DuplicateKey(yaml.YAMLError):
    """A mapping gives one key twice: YAML would keep the last without a word."""


class _UniqueKeyLoader(yaml.SafeLoader):
    pass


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


class ConfigError(ValueError):
    """A configuration value is missing or wrong. The message starts with the key path."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.path = path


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


# every section a config file may have, and who parses it (a misspelt one must not be ignored)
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
    "ipc",  # daemon/main.py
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


def section(d: Any, path: str, *, required: bool = True) -> Mapping[str, Any]:
    if d is None and not required:
        return {}
    if not isinstance(d, Mapping):
        raise ConfigError(path, f"expected a mapping, got {_show(d)}")
    return d


def check_keys(d: Mapping[str, Any], path: str, allowed: set[str]) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(f"{path}.{unknown[0]}", f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _show(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def number(
    d: Mapping[str, Any],
    key: str,
    path: str,
    default: float | None = None,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    allow_inf: bool = False,
) -> float:
    p = f"{path}.{key}"
    if key not in d or d[key] is None:
        if default is None:
            raise ConfigError(p, "missing (expected a number)")
        return default
    return as_number(d[key], p, lo=lo, hi=hi, lo_open=lo_open, allow_inf=allow_inf)


def as_number(
    v: Any,
    p: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    allow_inf: bool = False,
) -> float:
    want = "a number"
    if lo is not None:
        want += f" {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        want += f" <= {hi:g}"
    if isinstance(v, str) and allow_inf and v.strip().lower() in ("inf", ".inf", "infinity"):
        v = math.inf
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(p, f"expected {want}, got {_show(v)}")
    x = float(v)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise ConfigError(p, f"expected {want}, got {_show(v)}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ConfigError(p, f"expected {want}, got {_show(v)}")
    if hi is not None and x > hi:
        raise ConfigError(p, f"expected {want}, got {_show(v)}")
    return x


def vec3(
    d: Mapping[str, Any],
    key: str,
    path: str,
    default: Vec3 | None = None,
    *,
    lo: float | None = None,
    lo_open: bool = False,
    allow_inf: bool = False,
    hi: float | None = None,
) -> Vec3:
    """Three numbers; a single number is broadcast to all three joints."""
    p = f"{path}.{key}"
    if key not in d or d[key] is None:
        if default is None:
            raise ConfigError(p, "missing (expected 3 numbers, one per joint)")
        return default
    v = d[key]
    if isinstance(v, int | float | str) and not isinstance(v, bool):
        x = as_number(v, p, lo=lo, hi=hi, lo_open=lo_open, allow_inf=allow_inf)
        return (x, x, x)
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise ConfigError(p, f"expected 3 numbers (one per joint) or one number, got {_show(v)}")
    a, b, c = (
        as_number(x, f"{p}[{i}]", lo=lo, hi=hi, lo_open=lo_open, allow_inf=allow_inf) for i, x in enumerate(v)
    )
    return (a, b, c)


def flag(d: Mapping[str, Any], key: str, path: str, default: bool) -> bool:
    """A true / false key; ConfigError naming ``path.key`` otherwise."""
    v = d.get(key, default)
    if not isinstance(v, bool):
        raise ConfigError(f"{path}.{key}", f"expected true or false, got {v!r}")
    return v


def choice(d: Mapping[str, Any], key: str, path: str, options: tuple[str, ...], default: str | None) -> str:
    p = f"{path}.{key}"
    v = d.get(key, default)
    if v is None:
        raise ConfigError(p, f"missing (expected one of {', '.join(options)})")
    if v not in options:
        raise ConfigError(p, f"expected one of {', '.join(options)}, got {_show(v)}")
    return str(v)
