"""The schema's tree (config/schema.py builds it from a dataclass's type hints): a node per type, each
able to say what msgspec is to check (``spec``), to ready the data for it (``prepare``: a single number
broadcast to the joints, the word inf), to build the value from msgspec's result (``build``), and to say
what it expects in an error (``expect``). ``Key`` is a field's schema beside its type."""

from __future__ import annotations

import dataclasses
import importlib
import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union

import msgspec

from ndoarm.config.error import ConfigError

JOINTS = 3  # the joints of a per-joint triple (Vec3)
INF_WORDS = ("inf", ".inf", "infinity")


@dataclass(frozen=True, slots=True)
class Key:
    """The schema of one config key, beside its type and default."""

    why: str  # the description: what the key does (the JSON Schema's and the reference's)
    unit: str = ""  # "rad", "N m", "1/s", "" for a plain number or a word
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # lo itself is outside
    inf: bool = False  # the number may be inf (YAML .inf, or the word inf)
    choices: tuple[str, ...] | str | None = None  # the allowed words, or "module:NAME" of a registry
    source: str = ""  # CHOSEN, FOUND or derived: where the bound comes from
    default_note: str = ""  # where the default comes from when it is not a constant
    expect: str = ""  # how an error names what was expected, where the generated words fall short


class FieldError(ValueError):
    """A check across keys in a section's ``__post_init__`` failed; ``key`` is the key to blame."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


# --- the schema tree ------------------------------------------------------------------------------------


class Node:
    """A plain class, not a dataclass: the schema is built at every start-up of ndoctl and ndod, and a
    dataclass costs a millisecond to define."""

    _order: tuple[str, ...] = ()  # the constructor's arguments, in order; a missing one (key) is None
    key: Key | None

    def __init__(self, *args: Any) -> None:
        for i, name in enumerate(self._order):
            setattr(self, name, args[i] if i < len(args) else None)

    def spec(self, doc: bool = False) -> Any:  # the msgspec type; doc: with the JSON Schema's words
        raise NotImplementedError

    def prepare(self, v: Any) -> Any:
        """The data as msgspec is to check it (a single number broadcast, the word inf a float)."""
        return v

    def build(self, v: Any, path: str) -> Any:
        return v

    def expect(self) -> str:
        raise NotImplementedError

    def child(self, token: str | int) -> Node | None:
        return None


def _g(x: float) -> str:
    return f"{x:.12g}"  # the bound enforced, not a rounding of it


class Num(Node):
    _order = ("kind", "key")
    kind: type  # float or int
    key: Key | None

    def _meta(self) -> msgspec.Meta:
        k = self.key or Key("")
        kw: dict[str, Any] = {}
        # as the field's own kind: Meta(ge=0) == Meta(ge=0.0), and typing caches Annotated[...] by
        # equality, so a mixed one would make the JSON Schema depend on which was built first
        if k.lo is not None:
            kw["gt" if k.lo_open else "ge"] = self.kind(k.lo)
        if k.hi is not None:
            kw["le"] = self.kind(k.hi)
        return msgspec.Meta(**kw)

    def spec(self, doc: bool = False) -> Any:
        t = Annotated[self.kind, self._meta()]
        if doc and self.key is not None and self.key.inf:  # the JSON Schema takes the words too (document.py)
            t = Annotated[t, msgspec.Meta(extra_json_schema={"x-inf": True})]
        return t

    def prepare(self, v: Any) -> Any:
        if self.key and self.key.inf and isinstance(v, str):
            w = v.strip().lower()
            if w.lstrip("-+") in INF_WORDS:
                return -math.inf if w.startswith("-") else math.inf
        return v

    def build(self, v: Any, path: str) -> Any:
        if self.kind is float:
            v = float(v)
            if math.isnan(v) or (math.isinf(v) and not (self.key and self.key.inf)):
                raise ConfigError(path, f"expected {self.expect()}, got {v!r}")
            if math.isinf(v) and self.key and self.key.lo is not None and v < 0:
                raise ConfigError(path, f"expected {self.expect()}, got {v!r}")
        return v

    def bounds(self) -> str:
        k = self.key or Key("")
        s = ""
        if k.lo is not None:
            s += f" {'>' if k.lo_open else '>='} {_g(k.lo)}"
        if k.hi is not None:
            s += f" <= {_g(k.hi)}"
        return s

    def expect(self) -> str:
        if self.key and self.key.expect:
            return self.key.expect
        if self.kind is int:
            k = self.key or Key("")
            if k.lo is not None and k.hi is not None and not k.lo_open:
                return f"an integer {int(k.lo)}..{int(k.hi)}"
            return "an integer" + self.bounds()
        return "a number" + self.bounds() + (" or inf" if self.key and self.key.inf else "")


class Word(Node):
    _order = ("kind", "key")
    kind: type  # bool or str
    key: Key | None

    def choices(self) -> tuple[str, ...] | None:
        c = self.key.choices if self.key else None
        if isinstance(c, str):  # a registry elsewhere: its keys (read when first needed, no import edge)
            mod, name = c.split(":")
            c = tuple(getattr(importlib.import_module(mod), name))
        return c

    def spec(self, doc: bool = False) -> Any:
        c = self.choices()
        if c:
            return Literal[c]
        if self.kind is bool:
            return bool
        shortest = int(self.key.lo) if self.key and self.key.lo else None  # a string's lo: its least length
        return Annotated[str, msgspec.Meta(min_length=shortest, max_length=4096)]

    def build(self, v: Any, path: str) -> Any:
        if self.kind is str and "\0" in v:
            raise ConfigError(path, "expected a string without NUL")
        return v

    def expect(self) -> str:
        if self.key and self.key.expect:
            return self.key.expect
        if self.kind is bool:
            return "true or false"
        c = self.choices()
        return f"one of {', '.join(c)}" if c else "a string of at most 4096 characters"


class Lit(Node):
    _order = ("values", "key")
    values: tuple[Any, ...]
    key: Key | None

    def spec(self, doc: bool = False) -> Any:
        return Literal[self.values]

    def expect(self) -> str:
        return (self.key and self.key.expect) or f"one of {', '.join(map(str, self.values))}"


class Joints(Node):
    """A per-joint triple: three numbers, or one for all three."""

    _order = ("item", "key")
    item: Num
    key: Key | None

    def spec(self, doc: bool = False) -> Any:
        # not a union with the single number (msgspec 0.19-0.23 crash at exit on a union of a constrained
        # float and a tuple of them): ``prepare`` broadcasts it first; the JSON Schema says both
        e = self.item.spec(doc)
        t = tuple[e, e, e]
        return Annotated[t, msgspec.Meta(extra_json_schema={"x-joints": True})] if doc else t

    def prepare(self, v: Any) -> Any:
        v = self.item.prepare(v)
        if isinstance(v, int | float) and not isinstance(v, bool):
            return [v] * JOINTS
        return [self.item.prepare(x) for x in v] if isinstance(v, list | tuple) else v

    def build(self, v: Any, path: str) -> Any:
        return tuple(self.item.build(x, f"{path}[{i}]") for i, x in enumerate(v))

    def expect(self) -> str:
        return (self.key and self.key.expect) or (
            f"3 numbers{self.item.bounds()}{' or inf' if self.item.key and self.item.key.inf else ''}"
            " (one per joint) or one number"
        )

    def child(self, token: str | int) -> Node | None:
        return self.item if isinstance(token, int) else None


class Fixed(Node):
    _order = ("items", "key")
    items: tuple[Node, ...]
    key: Key | None

    def spec(self, doc: bool = False) -> Any:
        return tuple[tuple(i.spec(doc) for i in self.items)]  # type: ignore[misc]

    def prepare(self, v: Any) -> Any:
        if isinstance(v, list | tuple) and len(v) == len(self.items):
            return [n.prepare(x) for n, x in zip(self.items, v, strict=True)]
        return v

    def build(self, v: Any, path: str) -> Any:
        return tuple(n.build(x, f"{path}[{i}]") for i, (n, x) in enumerate(zip(self.items, v, strict=True)))

    def expect(self) -> str:
        return (self.key and self.key.expect) or f"a list of {len(self.items)}"

    def child(self, token: str | int) -> Node | None:
        return self.items[token] if isinstance(token, int) and token < len(self.items) else None


class Many(Node):
    _order = ("item", "key")
    item: Node
    key: Key | None

    def spec(self, doc: bool = False) -> Any:
        return tuple[self.item.spec(doc), ...]  # type: ignore[misc]

    def prepare(self, v: Any) -> Any:
        return [self.item.prepare(x) for x in v] if isinstance(v, list | tuple) else v

    def build(self, v: Any, path: str) -> Any:
        return tuple(self.item.build(x, f"{path}[{i}]") for i, x in enumerate(v))

    def expect(self) -> str:
        return (self.key and self.key.expect) or "a list"

    def child(self, token: str | int) -> Node | None:
        return self.item if isinstance(token, int) else None


class Opt(Node):
    _order = ("inner", "key")
    inner: Node
    key: Key | None

    def spec(self, doc: bool = False) -> Any:
        return Union[self.inner.spec(doc), None]  # noqa: UP007

    def prepare(self, v: Any) -> Any:
        return None if v is None else self.inner.prepare(v)

    def build(self, v: Any, path: str) -> Any:
        return None if v is None else self.inner.build(v, path)

    def expect(self) -> str:
        return (self.key and self.key.expect) or f"{self.inner.expect()}, or null"

    def child(self, token: str | int) -> Node | None:
        return self.inner.child(token)


class Either(Node):
    """One of several kinds (``tuple[int, int, int] | Literal["random"]``): msgspec tells them apart by
    the data's kind (a list, a word, a number), so at most one of each."""

    _order = ("options", "key")
    options: tuple[Node, ...]
    key: Key | None

    def spec(self, doc: bool = False) -> Any:
        return Union[tuple(o.spec(doc) for o in self.options)]  # noqa: UP007

    def _for(self, v: Any) -> Node:
        listy = isinstance(v, list | tuple)
        for o in self.options:
            if isinstance(o, Fixed | Many | Joints) == listy and (
                listy or isinstance(v, str) == isinstance(o, Lit | Word)
            ):
                return o
        return self.options[0]

    def prepare(self, v: Any) -> Any:
        return self._for(v).prepare(v)

    def build(self, v: Any, path: str) -> Any:
        return self._for(v).build(v, path)

    def expect(self) -> str:
        return (self.key and self.key.expect) or " or ".join(o.expect() for o in self.options)

    def child(self, token: str | int) -> Node | None:
        return next((c for o in self.options if (c := o.child(token)) is not None), None)


class Table(Node):
    """A mapping of names to anything (its own code checks the values: ``gains set``)."""

    _order = ("key",)
    key: Key | None

    def spec(self, doc: bool = False) -> Any:
        return dict[str, Any]

    def expect(self) -> str:
        return (self.key and self.key.expect) or "a mapping"


class Free(Node):
    _order = ("key",)
    key: Key | None

    def spec(self, doc: bool = False) -> Any:
        return Any

    def expect(self) -> str:
        return "anything"


def plain(v: Any) -> Any:
    """A default as JSON and YAML write it: lists for tuples, the word inf for infinity."""
    if isinstance(v, tuple | list):
        return [plain(x) for x in v]
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        keys = [f.name for f in dataclasses.fields(v) if f.init and f.metadata.get("config") is not False]
        return {k: plain(getattr(v, k)) for k in keys}
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return v
