"""The schema written out: the JSON Schema editors check a config with as it is typed
(``configs/schema.json``, ``ndoctl config schema``) and the reference tables of docs/config.md, both
generated from the dataclasses (config/schema.py), never by hand."""

from __future__ import annotations

import json
from typing import Any

import msgspec

from ndoarm.config.schema import (
    INF_WORDS,
    Either,
    Fixed,
    Free,
    Joints,
    Lit,
    Many,
    Node,
    Num,
    Opt,
    Section,
    Table,
    Word,
    plain,
    section_of,
)

SCHEMA_ID = "https://ndoarm.invalid/configs/schema.json"  # a name, not a place: editors use the file


def _joints(node: Any) -> Any:
    """A per-joint triple takes one number too, a number that may be inf the word too: the JSON Schema
    says so (the Struct has only the array and the float: the loader's ``prepare`` does the rest)."""
    if isinstance(node, dict):
        if node.pop("x-inf", False):
            number = {k: node.pop(k) for k in ("type", "minimum", "exclusiveMinimum", "maximum") if k in node}
            words = [*INF_WORDS, *(f"+{w}" for w in INF_WORDS)]
            if "minimum" not in number and "exclusiveMinimum" not in number:
                words += [f"-{w}" for w in INF_WORDS]
            node["anyOf"] = [number, {"enum": words}]
        if node.pop("x-joints", False):
            item = dict(node["prefixItems"][0])
            array = {
                k: node.pop(k) for k in ("type", "minItems", "maxItems", "prefixItems", "items") if k in node
            }
            node["anyOf"] = [item, array]
        for v in list(node.values()):
            _joints(v)
    elif isinstance(node, list):
        for v in node:
            _joints(v)
    return node


def _lenient(node: Any) -> Any:
    """No ``required``: a file may give part of a section and take the rest from the file it extends
    (the loader checks what is required after the merge). ``node`` is a schema; its ``properties`` and
    ``$defs`` map names (a key may be called "required") to schemas."""
    if isinstance(node, dict):
        if isinstance(node.get("required"), list):
            del node["required"]
        for k, v in node.items():
            if k in ("properties", "$defs") and isinstance(v, dict):
                for sub in v.values():
                    _lenient(sub)
            elif isinstance(v, dict | list):
                _lenient(v)
    elif isinstance(node, list):
        for v in node:
            _lenient(v)
    return node


def json_schema(cls: type, title: str) -> dict[str, Any]:
    out = _lenient(_joints(msgspec.json.schema(section_of(cls).spec(doc=True))))
    root = out["$defs"][out["$ref"].rsplit("/", 1)[1]]
    root["properties"]["extends"] = {
        "type": "string",
        "description": "a shipped config's name or a path (relative to this file) loaded first; this file's"
        " keys are merged over it",
    }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": SCHEMA_ID,
        "title": title,
        **out,
    }


def json_text(cls: type, title: str) -> str:
    return json.dumps(json_schema(cls, title), indent=1, sort_keys=True) + "\n"


# --- the reference --------------------------------------------------------------------------------------


def _type(node: Node) -> str:
    if isinstance(node, Opt):
        return f"{_type(node.inner)} or null"
    if isinstance(node, Num):
        return "number" if node.kind is float else "integer"
    if isinstance(node, Word):
        c = node.choices()
        return " \\| ".join(c) if c else ("bool" if node.kind is bool else "string")
    if isinstance(node, Lit):
        return " \\| ".join(map(str, node.values))
    if isinstance(node, Joints):
        return "3 numbers (or 1)"
    if isinstance(node, Fixed):
        return f"list of {len(node.items)}"
    if isinstance(node, Many):
        return "list"
    if isinstance(node, Table | Section):
        return "mapping"
    if isinstance(node, Free):
        return "any"
    if isinstance(node, Either):
        return " or ".join(_type(o) for o in node.options)
    return "?"


def _bound(node: Node) -> str:
    if isinstance(node, Opt):
        return _bound(node.inner)
    if isinstance(node, Joints):
        node = node.item
    if isinstance(node, Fixed) and node.items and isinstance(node.items[0], Num | Fixed):
        return _bound(node.items[0])
    if isinstance(node, Many):
        return _bound(node.item)
    if isinstance(node, Either):
        return next((b for o in node.options if (b := _bound(o))), "")
    if isinstance(node, Num):
        b = node.bounds().strip()
        if node.key and node.key.inf:
            b += " or inf" if b else "inf allowed"
        return b.replace("<=", "≤").replace(">=", "≥")
    return ""


def _cell(x: Any) -> str:
    return str(x).replace("|", "\\|").replace("\n", " ")


def _default(sec: Section, name: str) -> str:
    node = sec.fields[name][0]
    k = node.key
    if k is not None and k.default_note:
        return _cell(k.default_note)
    if name in sec.defaults:
        return "`" + json.dumps(plain(sec.defaults[name])).replace("|", "\\|") + "`"
    if isinstance(node, Section):
        return "(its keys')"
    return "required" if sec.fields[name][1] else ""


def _rows(sec: Section, prefix: str, out: list[str], subs: list[tuple[str, Section]]) -> None:
    for name, (node, _) in sec.fields.items():
        key = f"{prefix}{name}"
        inner = node.inner if isinstance(node, Opt) else node
        item = inner.item if isinstance(inner, Many) else None
        if isinstance(inner, Section):
            subs.append((key, inner))
            continue
        if isinstance(item, Section):
            subs.append((f"{key}[]", item))
        if isinstance(inner, Fixed) and inner.items and isinstance(inner.items[0], Section):
            subs.append((f"{key}[]", inner.items[0]))
        k = node.key
        why = _cell(k.why) if k else ""
        unit = _cell(k.unit) if k and k.unit else ""
        out.append(f"| `{key}` | {_type(node)} | {unit} | {_bound(node)} | {_default(sec, name)} | {why} |")


def reference(cls: type, sections: dict[str, str]) -> str:
    """docs/config.md's tables: one per section (and per nested mapping), from ``cls``'s fields."""
    root = section_of(cls)
    lines: list[str] = []
    for name, (node, _) in root.fields.items():
        inner = node.inner if isinstance(node, Opt) else node
        if isinstance(inner, Many | Fixed):
            inner = inner.item if isinstance(inner, Many) else inner.items[0]
        lines += [f"## `{name}`", "", sections.get(name, ""), ""]
        if not isinstance(inner, Section):
            k = node.key
            lines += [f"{_type(node)}: {_cell(k.why) if k else ''}", ""]
            continue
        todo: list[tuple[str, Section]] = [(name, inner)]
        while todo:
            title, sec = todo.pop(0)
            subs: list[tuple[str, Section]] = []
            if title != name:
                lines += [f"### `{title}`", ""]
            lines += ["| key | type | unit | bound | default | description |", "|---|---|---|---|---|---|"]
            _rows(sec, "", lines, subs)
            lines.append("")
            todo = [(f"{title}.{t}", s) for t, s in subs] + todo
    return "\n".join(lines).rstrip() + "\n"
