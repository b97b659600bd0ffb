"""ndoctl's local verbs: plot a recording, the offline simulator, DBC generation and checks."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ndoarm.cli.output import EXIT_FAILED, EXIT_OK, EXIT_USAGE, _err, _out


def _cmd_plot(args: argparse.Namespace) -> int:
    from ndoarm.telemetry import plot_recording

    try:
        files = plot_recording(args.file, args.out or Path(args.file).with_suffix(""), truth=args.truth)
    except (OSError, ValueError) as exc:
        _err(f"ndoctl plot: {args.file}: {exc}")
        return EXIT_USAGE
    if args.json:
        _out(json.dumps({"ok": True, "result": [str(f) for f in files]}))
    else:
        for f in files:
            _out(f"wrote {f}")
    return EXIT_OK


def _cmd_sweep(args: argparse.Namespace, names: list[str]) -> int:
    from ndoarm.config import ConfigError
    from ndoarm.offline import stderr_progress
    from ndoarm.offline.sweep import GRID, cases, run_sweep

    scenarios = ["paper-sim", "platform"] if args.scenario == "both" else [args.scenario]
    q = {"both": (True, False), "on": (True,), "off": (False,)}[args.quantize]
    grid = {
        "hbar": args.hbar or GRID["hbar"],
        "payload_kg": args.payload or GRID["payload_kg"],
        "friction": args.friction or GRID["friction"],
        "quantize": q,
        "duration": args.duration,
        "imperfection": tuple(args.imperfection) if args.imperfection else GRID["imperfection"],
    }
    try:
        todo = cases(scenarios, names, grid)
        res = run_sweep(
            todo, args.out, args.executor, args.jobs, progress=stderr_progress, figures=not args.no_figures
        )
    except (ConfigError, ValueError) as exc:
        _err(f"ndoctl simulate --sweep: {exc}")
        return EXIT_USAGE
    if args.json:
        _out(json.dumps({k: v for k, v in res.items() if k != "rows"}))
    else:
        sys.stdout.write(Path(args.out, "sweep.md").read_text())
        _out(f"\nwrote {args.out}/sweep.json, sweep.md and sweep.png ({res['wall_s']:.0f} s)")
    return EXIT_OK


def _cmd_imperfections(args: argparse.Namespace, names: list[str]) -> int:
    from ndoarm.offline import stderr_progress
    from ndoarm.offline.imperfections import ahead, format_table, table

    scenarios = ["paper-sim", "platform"] if args.scenario == "both" else [args.scenario]
    rows = table(scenarios, names, duration=args.duration, jobs=args.jobs, progress=stderr_progress)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    behind = {
        "ndo-bgftsmc vs ndo-lsmc": ahead(rows),
        "ndo-bgftsmc+all vs ndo-lsmc": ahead(rows, "ndo-lsmc", "ndo-bgftsmc+all"),
        "ndo-bgftsmc+all vs ndo-lsmc+all": ahead(rows, "ndo-lsmc+all", "ndo-bgftsmc+all"),
    }
    (out / "imperfections.json").write_text(json.dumps({"rows": rows, "not_ahead": behind}, indent=2))
    (out / "imperfections.md").write_text(format_table(rows))
    if args.json:
        _out(json.dumps({"rows": len(rows), "not_ahead": behind}))
    else:
        sys.stdout.write(format_table(rows))
        for what, where in behind.items():
            _out(f"\n{what}: not ahead at {where or 'none'}")
        _out(f"wrote {out}/imperfections.json and imperfections.md")
    return EXIT_OK


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ndoarm.config import ConfigError
    from ndoarm.offline import MODES, default_controllers, run_comparison, stderr_progress

    try:
        names = default_controllers(args.controller)
    except ValueError as exc:
        _err(f"ndoctl simulate: {exc}")
        return EXIT_USAGE
    if args.sweep:
        return _cmd_sweep(args, names)
    if args.imperfections:
        from ndoarm.offline.imperfections import CONTROLLERS

        return _cmd_imperfections(args, names if args.controller != "all" else list(CONTROLLERS))
    if args.scenario == "both":
        _err("ndoctl simulate: --scenario both is for --sweep; name one scenario")
        return EXIT_USAGE
    modes = list(MODES) if args.mode == "both" else [args.mode]
    status = EXIT_OK
    for mode in modes:
        out = args.out if len(modes) == 1 else f"{args.out}/{mode}"
        try:
            res = run_comparison(
                args.scenario,
                names,
                mode,
                out,
                with_step=args.disturbance_step,
                jobs=args.jobs,
                figures=not args.no_figures,
                progress=stderr_progress,
            )
        except (ConfigError, KeyError) as exc:
            _err(f"ndoctl simulate: config error: {exc}")
            return EXIT_USAGE
        if args.json:
            _out(json.dumps(res))
        else:
            sys.stdout.write(Path(out, "table.md").read_text())
            _out(f"\nwrote {out}/metrics.json, {out}/table.md and figures ({res['wall_s']:.1f} s)\n")
        unstable = [name for name, m in res["controllers"].items() if not m["stable"]]
        if unstable:
            why = (
                f"{mode} mode: {', '.join(unstable)} not stable (a non-finite state, |e| >= pi after 1 s,"
                " or the error of the last fifth > 1.5x that of 1..3 s)"
            )
            _err(f"ndoctl simulate: exit {EXIT_FAILED}: {why}; see {out}/metrics.json")
            status = EXIT_FAILED
    return status


def _cmd_dbc(args: argparse.Namespace) -> int:
    from ndoarm.motor import dbcgen

    if args.action == "generate":
        wrote = [str(p) for p in dbcgen.write_all(args.dir)]
        if args.json:
            _out(json.dumps({"ok": True, "result": {"wrote": wrote}}))
        for path in [] if args.json else wrote:
            _out(f"wrote {path}")
        return EXIT_OK
    stale = [str(p) for p in dbcgen.check_all(args.dir)]
    if args.json:
        _out(json.dumps({"ok": not stale, "result": {"dir": str(args.dir), "stale": stale}}))
    for path in [] if args.json else stale:
        _err(f"ndoctl dbc check: {path} differs from the motor table (run: ndoctl dbc generate)")
    return EXIT_FAILED if stale else EXIT_OK
