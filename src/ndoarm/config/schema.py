"""The config schema's machinery. A config section is a frozen dataclass whose fields carry their schema in
``Annotated[..., Key(...)]`` (description, unit, bounds, choices, where the bound comes from) and their
default; ``load(cls, data, path)`` checks a mapping against it and returns the dataclass, the value the
loop uses. Each key is written once: its field.

msgspec does the checking (types, bounds, unknown keys at every depth): a Struct is generated from each
dataclass (once, cached), the data converted to it, then the dataclass built from it: a single number
given for a per-joint triple broadcast to the three joints, a non-finite number refused unless the key
takes ``inf``, and each dataclass's ``__post_init__`` run for the checks across keys (``FieldError``
names the key). Every failure is a ConfigError naming the path, the value and the bound (config/check.py).

Why msgspec and not pydantic: measured here (docs/results/2026-12-21-config-schema.md), importing and
building pydantic's validators costs ndoctl's start-up ~180 ms against msgspec's ~30 ms, and the issue's
bound is 50 ms; msgspec validates into the stdlib dataclasses themselves and exports JSON Schema.
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from typing import Annotated, Any, Literal, Union

import msgspec

from ndoarm.config.check import collect
from ndoarm.config.error import ConfigError
from ndoarm.config.nodes import (  # noqa: F401 (the schema's names, one import)
    INF_WORDS,
    JOINTS,
    Either,
    FieldError,
    Fixed,
    Free,
    Joints,
    Key,
    Lit,
    Many,
    Node,
    Num,
    Opt,
    Table,
    Word,
    plain,
)

Vec3 = tuple[float, float, float]
Pair = tuple[float, float]


class Section(Node):
    """A dataclass: its fields by name, each (node, required); its defaults (for the docs)."""

    _order = (
        "cls",
        "fields",
        "key",
        "defaults",
        "_struct",
    )
    cls: type
    fields: dict[str, tuple[Node, bool]]
    defaults: dict[str, Any]
    _struct: Any

    def __init__(self, cls: type, fields: dict[str, tuple[Node, bool]]) -> None:
        super().__init__(cls, fields)
        self.defaults = {}

    def spec(self, doc: bool = False) -> Any:
        """The Struct msgspec checks the data with (doc: the one with each key's words and default, for
        the JSON Schema: building those Annotated types costs the loader's start-up, so it is apart)."""
        if self._struct is None:
            self._struct = {}
        if doc not in self._struct:
            specs = []
            for name, (node, required) in self.fields.items():
                t = node.spec(doc)
                extra = {"default": plain(self.defaults[name])} if doc and name in self.defaults else {}
                if doc and node.key is not None and (node.key.why or node.key.unit):
                    t = Annotated[t, msgspec.Meta(description=describe(node), extra_json_schema=extra)]
                elif extra:
                    t = Annotated[t, msgspec.Meta(extra_json_schema=extra)]
                if required and not (node.key and node.key.default_note):
                    specs.append((name, t))
                else:  # a default of the dataclass's, or one the loader fills in from another section
                    specs.append((name, Union[t, msgspec.UnsetType], msgspec.UNSET))  # noqa: UP007
            self._struct[doc] = msgspec.defstruct(
                self.cls.__name__, specs, kw_only=True, forbid_unknown_fields=True, module=self.cls.__module__
            )
        return self._struct[doc]

    def prepare(self, v: Any) -> Any:
        if not isinstance(v, dict):
            return v
        out = dict(v)
        for name, x in v.items():
            f = self.fields.get(name) if isinstance(name, str) else None
            if f is not None:
                out[name] = f[0].prepare(x)
        return out

    def build(self, v: Any, path: str) -> Any:
        kw = {}
        for name, (node, required) in self.fields.items():
            x = getattr(v, name)
            where = f"{path}.{name}" if path else name
            if x is not msgspec.UNSET:
                kw[name] = node.build(x, where)
            elif required:  # a default from elsewhere (Key.default_note) that nobody filled in
                note = node.key.default_note if node.key else ""
                raise ConfigError(where, f"missing (its default, {note}, could not be worked out)")
        try:
            return self.cls(**kw)
        except FieldError as exc:
            raise ConfigError(f"{path}.{exc.key}" if path else exc.key, str(exc)) from None
        except (ValueError, TypeError) as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(path or self.cls.__name__, str(exc)) from None

    def expect(self) -> str:
        return (self.key and self.key.expect) or "a mapping"

    def child(self, token: str | int) -> Node | None:
        f = self.fields.get(token) if isinstance(token, str) else None
        return f[0] if f else None


def describe(node: Node) -> str:
    k = node.key
    if k is None:
        return ""
    return k.why + (f" [{k.unit}]" if k.unit else "")


# --- from type hints to the tree -------------------------------------------------------------------------


def _node(tp: Any, key: Key | None) -> Node:
    origin = typing.get_origin(tp)
    if origin is Annotated:
        base, *meta = typing.get_args(tp)
        k = next((m for m in meta if isinstance(m, Key)), key)
        return _node(base, k)
    if tp is float or tp is int:
        return Num(tp, key)
    if tp is bool or tp is str:
        return Word(tp, key)
    if tp is Any:
        return Free(key)
    if origin is Literal:
        return Lit(typing.get_args(tp), key)
    if origin in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = (
            _node(args[0], key) if len(args) == 1 else Either(tuple(_node(a, _leaf(key)) for a in args), key)
        )
        return Opt(inner, key) if len(args) < len(typing.get_args(tp)) else inner
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return Many(_node(args[0], _leaf(key)), key)
        if len(args) == JOINTS and all(a is float for a in args):
            return Joints(Num(float, _leaf(key)), key)
        return Fixed(tuple(_node(a, _leaf(key)) for a in args), key)
    if origin is dict:
        return Table(key)
    if dataclasses.is_dataclass(tp):
        return section_of(tp)  # type: ignore[arg-type]
    raise TypeError(f"unsupported config type {tp!r}")


def _leaf(key: Key | None) -> Key | None:
    """The key of a container's items: its bounds and inf, not its words."""
    if key is None:
        return None
    return Key("", key.unit, key.lo, key.hi, key.lo_open, key.inf)


@functools.cache
def section_of(cls: type) -> Section:
    hints = typing.get_type_hints(cls, include_extras=True)
    fields: dict[str, tuple[Node, bool]] = {}
    sec = Section(cls, fields)
    for f in dataclasses.fields(cls):
        if not f.init or f.metadata.get("config") is False:
            continue
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        fields[f.name] = (_node(hints[f.name], None), required)
        if f.default is not dataclasses.MISSING and not dataclasses.is_dataclass(f.default):
            sec.defaults[f.name] = f.default
    return sec


# --- loading -------------------------------------------------------------------------------------------


def load(cls: type, data: Any, path: str = "") -> Any:
    """``data`` (a mapping; None for an absent section) as the dataclass ``cls``: msgspec checks it in
    one pass; when it refuses, config/check.py walks the data to name the first error (its path, the
    value, what was expected), and each dataclass's own checks run as it is built. ConfigError."""
    sec = section_of(cls)
    if data is None:
        data = {}
    try:
        s = msgspec.convert(sec.prepare(data), sec.spec())
    except msgspec.ValidationError as exc:
        found: list[ConfigError] = []
        collect(sec, data, path, found)
        raise (found[0] if found else ConfigError(path or cls.__name__, str(exc))) from None
    return sec.build(s, path)


def errors(cls: type, data: Any, path: str = "") -> tuple[list[ConfigError], Any]:
    """Every error of ``data`` against ``cls`` (the schema's; then, when there are none, the first of the
    dataclasses' own checks as they are built), and the dataclass when there were none."""
    sec = section_of(cls)
    out: list[ConfigError] = []
    collect(sec, {} if data is None else data, path, out)
    if out:
        return out, None
    try:
        return [], sec.build(msgspec.convert(sec.prepare(data or {}), sec.spec()), path)
    except ConfigError as exc:
        return [exc], None
    except msgspec.ValidationError as exc:  # the walk and msgspec disagree: say what msgspec said
        return [ConfigError(path or cls.__name__, str(exc))], None
