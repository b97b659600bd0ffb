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
    """The safe loader (libyaml's parser where PyYAML has it: ~10x faster than the Python one) reading
    YAML 1.2's core schema, as the editors' YAML language server does: true / false only (``yes``,
    ``on`` are words), decimal integers (``010`` is ten; ``0o17``, ``0x1f``), floats with or without a
    dot (``1e9``), no sexagesimal ``1:30``; and a key given twice, or a key that is not a scalar, refused."""


_BOOL, _INT, _FLOAT = "tag:yaml.org,2002:bool", "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
_MERGE = "tag:yaml.org,2002:merge"
_UniqueKeyLoader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in rules if tag not in (_BOOL, _INT, _FLOAT)]
    for first, rules in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
for _tag, _rx, _first in (
    (_BOOL, r"^(?:true|True|TRUE|false|False|FALSE)$", "tTfF"),
    (_INT, r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$", "-+0123456789"),
    (
        _FLOAT,
        r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$",
        "-+0123456789.",
    ),
):
    _UniqueKeyLoader.add_implicit_resolver(_tag, re.compile(_rx), list(_first))


def _int12(loader: _UniqueKeyLoader, node: yaml.ScalarNode) -> int:
    v = str(loader.construct_scalar(node))
    if v.startswith(("0o", "0x")):
        return int(v[2:], 8 if v[1] == "o" else 16)
    return int(v, 10)  # YAML 1.2: 010 is ten, not eight


def _unique_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: dict[Any, tuple[int, int]] = {}
    for key_node, _ in node.value:
        if key_node.tag == _MERGE:  # ``<<: *base``: the constructor merges it
            continue
        if not isinstance(key_node, yaml.ScalarNode):
            m = key_node.start_mark
            raise DuplicateKey(
                f"line {m.line + 1} column {m.column + 1}: a key must be a name, not a list or mapping"
            )
        key = loader.construct_object(key_node, deep=True)
        at = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
        if key in seen:
            where = (
                f"lines {seen[key][0]} and {at[0]}"
                if seen[key][0] != at[0]
                else f"line {at[0]}, columns {seen[key][1]} and {at[1]}"
            )
            raise DuplicateKey(f"{key}: given twice ({where})")
        seen[key] = at
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _unique_mapping)
_UniqueKeyLoader.add_constructor(_INT, _int12)


class _Dumper(yaml.SafeDumper):
    """Writes what ``parse_yaml`` reads back the same (a string that looks like a YAML 1.2 number quoted)."""


_Dumper.yaml_implicit_resolvers = _UniqueKeyLoader.yaml_implicit_resolvers


def parse_yaml(text: str) -> Any:
    """yaml.safe_load, YAML 1.2's core schema, refusing a key given twice in one mapping (DuplicateKey, a
    yaml.YAMLError)."""
    return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader: no arbitrary objects


def dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=None, width=100)


# --- generic helpers ------------------------------------------------------------------------------


def deep_merge(base: Any, over: Any) -> Any:
    """``over`` on top of ``base``: mappings merge key by key, anything else replaces; an empty key
    (null, e.g. a section whose keys are all commented out) over a mapping keeps the mapping."""
    if over is None and isinstance(base, dict):
        return base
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
    "safety",  # daemon/safety_config.py
    "telemetry",  # daemon/config.py
    "trajectories",  # daemon/config.py
    "ipc",  # ipc/__init__.py
    "homing",  # daemon/homing_config.py
    "streaming",  # daemon/streaming.py
    "ros2",  # ros2/config.py
    "foxglove",  # telemetry/foxglove.py
    "note",  # free text
)


Where = dict[tuple[str | int, ...], tuple[str, int, int]]  # a key's path -> (file, line, column)


def positions(text: str, name: str) -> Where:
    """Where each key and item of a YAML text is (1-based line and column): a key's own position, an
    item's start; a node reached again through an alias is not walked again (its anchor's position
    stands). Empty when the text is not YAML or nests too deep (the loader says why)."""
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return {}
    out: Where = {}
    seen: set[int] = set()

    def walk(node: yaml.Node, path: tuple[str | int, ...]) -> None:
        if id(node) in seen:  # an alias: a billion laughs must not be walked a billion times
            return
        seen.add(id(node))
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                sub = (*path, k.value if isinstance(k, yaml.ScalarNode) else "?")
                out[sub] = (name, k.start_mark.line + 1, k.start_mark.column + 1)
                walk(v, sub)
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                sub = (*path, i)
                out[sub] = (name, v.start_mark.line + 1, v.start_mark.column + 1)
                walk(v, sub)

    try:
        if root is not None:
            walk(root, ())
    except RecursionError:
        return {}
    return out


def _extended(including: Path, base: str) -> Path:
    """The file ``extends: base`` names: a path (FILE.yaml, or with a directory) relative to the file
    that says it, else a shipped config's name; never the working directory's."""
    if Path(base).suffix in (".yaml", ".yml") or "/" in base:
        return including.parent / base
    try:
        return resolve_config(base)
    except ConfigError:
        raise ConfigError(
            f"{including}: extends", f"{base!r}: neither a file beside it nor a shipped config"
        ) from None


def located(path: str | Path, _depth: int = 0) -> Where:
    """``positions`` of a config file and the files it extends, the file's own winning (as its keys do):
    where it sets a key, nothing under that key comes from the file it extends."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_CONFIG_BYTES:
            return {}
        text = p.read_text()
    except (OSError, UnicodeDecodeError):
        return {}
    own = positions(text, str(p))
    try:
        base = (parse_yaml(text) or {}).get("extends")
        if not isinstance(base, str) or _depth > 4:
            return own
        under = located(_extended(p, base), _depth + 1)
    except (yaml.YAMLError, AttributeError, ConfigError, RecursionError, ValueError, TypeError):
        return own
    parents = {k[:-1] for k in own}
    lists = {k[:-1] for k in own if isinstance(k[-1], int)}
    replaced = {k for k in own if k not in parents or k in lists}  # a scalar or a list: not merged
    kept = {k: v for k, v in under.items() if not any(k[:i] in replaced for i in range(1, len(k)))}
    return {**kept, **own}


MAX_CONFIG_BYTES = 1 << 20  # CHOSEN: the shipped configs are 1-5 KiB; a larger file is not a config


def read_yaml(path: Path) -> Any:
    """One YAML file as it is (no ``extends``); ConfigError naming the file (and the line and column the
    parser gives) when it cannot be read, is too large, is not YAML or gives a key twice."""
    try:
        if path.stat().st_size > MAX_CONFIG_BYTES:
            raise ConfigError(str(path), f"larger than {MAX_CONFIG_BYTES} bytes: not a config file")
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        why = exc.strerror if isinstance(exc, OSError) else f"not UTF-8 text (byte {exc.start})"
        raise ConfigError(str(path), f"cannot read config file ({why})") from None
    try:
        return parse_yaml(text)
    except DuplicateKey as exc:
        raise ConfigError(str(path), str(exc)) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        err = ConfigError(str(path), f"not valid YAML: {exc}")
        if mark is not None:
            err.line, err.column = mark.line + 1, mark.column + 1
        raise err from None
    except RecursionError:
        raise ConfigError(str(path), "nested too deep to be a config") from None
    except (ValueError, TypeError) as exc:  # a tag's constructor: !!int 1.5
        raise ConfigError(str(path), f"not valid YAML: {exc}") from None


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
        data = deep_merge(load_yaml(_extended(p, base), _depth + 1), data)
    return data


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped inside the package (``ndoarm/data/NAME.yaml``)."""
    ref = resources.files("ndoarm").joinpath("data", f"{name}.yaml")
    return Path(str(ref))


def resolve_config(name_or_path: str) -> Path:
    """A config file's path (a name ending .yaml / .yml, or with a directory in it), or a shipped
    config's name (sim, vcan, can0, platform, paper-sim): a bare name is never looked up in the working
    directory (a file called ``platform`` there must not stand in for the shipped parameter set)."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or "/" in name_or_path:
        return p
    b = builtin_config_path(name_or_path)
    if not name_or_path or not b.exists():
        raise ConfigError(name_or_path or "''", "neither a config file (FILE.yaml) nor a shipped config name")
    return b
