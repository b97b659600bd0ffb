"""``ndoctl config``: check a config file (every error with its path, line and column), show the effective
config (after ``extends:`` and the defaults), and write or check the JSON Schema and the reference that
are generated from the schema (configs/schema.json, docs/config.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ndoarm.cli.output import EXIT_FAILED, EXIT_OK, EXIT_USAGE, _err, _out


def _cmd_config(args: argparse.Namespace) -> int:
    from ndoarm import schema

    if args.action == "check":
        if not args.file:
            _err("ndoctl config check: which file? (ndoctl config check FILE)")
            return EXIT_USAGE
        problems = schema.check_file(args.file)
        if args.json:
            _out(json.dumps({"ok": not problems, "result": {"file": args.file, "errors": problems}}))
        elif not problems:
            _out(f"{args.file}: ok")
        for p in [] if args.json else problems:
            where = f"{p['file']}:{p['line']}:{p['column']}: " if p.get("line") else f"{p['file']}: "
            _err(f"{where}{p['message']}")
        return EXIT_USAGE if problems else EXIT_OK
    if args.action == "show":
        target = args.file or args.config
        try:
            eff = schema.effective(target)
        except ValueError as exc:  # a ConfigError
            if args.json:
                _out(json.dumps({"ok": False, "error": {"code": "bad_config", "message": str(exc)}}))
            else:
                _err(f"ndoctl config show: {exc}")
            return EXIT_USAGE
        if args.json:
            _out(json.dumps({"ok": True, "result": eff}))
        else:
            from ndoarm.config import dump_yaml

            _out(dump_yaml(eff).rstrip())
        return EXIT_OK
    # schema: write or check the generated files
    wrote, stale = [], []
    for path, text in schema.generated(Path(args.dir), Path(args.docs)).items():
        if args.write:
            path.write_text(text)
            wrote.append(str(path))
        elif not path.exists() or path.read_text() != text:
            stale.append(str(path))
    if args.json:
        _out(json.dumps({"ok": not stale, "result": {"wrote": wrote, "stale": stale}}))
    for p in [] if args.json else wrote:
        _out(f"wrote {p}")
    for p in [] if args.json else stale:
        _err(f"ndoctl config schema: {p} differs from the schema (run: ndoctl config schema --write)")
    if not args.write and not stale and not args.json:
        _out("schema.json and the reference are up to date")
    return EXIT_FAILED if stale else EXIT_OK


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    c = sub.add_parser(
        "config",
        help="check a config file, show the effective config, or write / check the generated schema",
        parents=[common],
    )
    c.add_argument("action", choices=["check", "show", "schema"])
    c.add_argument("file", nargs="?", help="check: the file; show: a file or shipped name (or --config)")
    c.add_argument("--config", default="sim", help="show: the config (default: sim)")
    c.add_argument("--write", action="store_true", help="schema: write the files instead of checking them")
    c.add_argument("--dir", default="configs", help="schema: where schema.json goes (default: configs)")
    c.add_argument("--docs", default="docs/config.md", help="schema: the reference (default: docs/config.md)")
    c.set_defaults(func=_cmd_config)
