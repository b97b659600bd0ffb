"""Every error of a config's data against its schema, each with its path, the value and what was expected:
the data walked along the schema's tree (config/nodes.py), each key checked as msgspec checks it (a
leaf converted with the leaf's own type), so one error never hides another (msgspec stops at its first)
and a key's name can never be mistaken for a path. The loader (config/schema.py ``load``) calls it only
when msgspec refused the data, for the first error; ``errors`` there (``ndoctl config check``) for all."""

from __future__ import annotations

import re
from typing import Any

import msgspec

from ndoarm.config.error import ConfigError
from ndoarm.config.nodes import Either, Fixed, Joints, Many, Node, Num, Opt

_NUMBER = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")  # a number if unquoted


def show(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _at(path: str, key: str | int) -> str:
    return f"{path}[{key}]" if isinstance(key, int) else (f"{path}.{key}" if path else str(key))


def _refused(node: Node, v: Any, path: str, out: list[ConfigError]) -> None:
    got = show(v)
    if isinstance(v, str) and isinstance(node, Num | Joints) and _NUMBER.match(v.strip()):
        got += " (a string: write the number without quotes)"
    out.append(ConfigError(path, f"expected {node.expect()}, got {got}"))


def _accepts(node: Node, v: Any) -> bool:
    try:
        msgspec.convert(node.prepare(v), node.spec())
        return True
    except msgspec.ValidationError:
        return False


def collect(node: Node, v: Any, path: str, out: list[ConfigError]) -> None:
    """Append to ``out`` every error of ``v`` against ``node``."""
    if isinstance(node, Opt):
        if v is None:
            return
        if hasattr(node.inner, "fields") or isinstance(node.inner, Fixed | Many | Joints | Either):
            collect(node.inner, v, path, out)
        elif not _accepts(node.inner, v):
            _refused(node, v, path, out)  # "..., or null"
    elif hasattr(node, "fields"):  # a Section (config/schema.py, which imports this module)
        if not isinstance(v, dict):
            _refused(node, v, path, out)
            return
        for k, x in v.items():
            if not isinstance(k, str):
                out.append(ConfigError(_at(path, show(k)), "a key is a name (text), not a number or a value"))
            elif k not in node.fields:
                out.append(
                    ConfigError(_at(path, k), f"unknown key (allowed: {', '.join(sorted(node.fields))})")
                )
            else:
                collect(node.fields[k][0], x, _at(path, k), out)
        for name, (child, required) in node.fields.items():
            if required and name not in v and not (child.key and child.key.default_note):
                out.append(ConfigError(_at(path, name), f"missing (expected {child.expect()})"))
    elif isinstance(node, Joints):
        if isinstance(v, list | tuple) and len(v) == 3:
            for i, x in enumerate(v):
                collect(node.item, x, _at(path, i), out)
        elif (
            isinstance(v, int | float | str)
            and not isinstance(v, bool)
            and not isinstance(node.item.prepare(v), str)
        ):
            collect(node.item, v, path, out)  # one number for the three joints: no index
        else:
            _refused(node, v, path, out)
    elif isinstance(node, Fixed):
        if isinstance(v, list | tuple) and len(v) == len(node.items):
            for i, (child, x) in enumerate(zip(node.items, v, strict=True)):
                collect(child, x, _at(path, i), out)
        else:
            _refused(node, v, path, out)
    elif isinstance(node, Many):
        if isinstance(v, list | tuple):
            for i, x in enumerate(v):
                collect(node.item, x, _at(path, i), out)
        else:
            _refused(node, v, path, out)
    elif isinstance(node, Either):
        if not _accepts(node, v):
            listy = [o for o in node.options if isinstance(o, Fixed | Many | Joints)]
            if isinstance(v, list | tuple) and len(listy) == 1:  # name the item at fault
                before = len(out)
                collect(listy[0], v, path, out)
                if len(out) > before:
                    return
            _refused(node, v, path, out)
    elif not _accepts(node, v):
        _refused(node, v, path, out)
