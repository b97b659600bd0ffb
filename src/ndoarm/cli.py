"""ndoctl: the operator's command line. Verbs available so far: ``simulate`` (offline paper comparison),
``dbc generate|check`` (DBC files from the motor table). Exit codes: 0 ok, 1 the run failed its own
checks (e.g. an unstable controller), 2 bad input (config, arguments)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ndoarm.config import ConfigError
    from ndoarm.offline import MODES, default_controllers, run_comparison, stderr_progress

    try:
        names = default_controllers(args.controller)
    except ValueError as exc:
        sys.stderr.write(f"ndoctl simulate: {exc}\n")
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
            sys.stderr.write(f"ndoctl simulate: config error: {exc}\n")
            return EXIT_USAGE
        if args.json:
            sys.stdout.write(json.dumps(res) + "\n")
        else:
            from pathlib import Path

            sys.stdout.write(Path(out, "table.md").read_text())
            sys.stdout.write(
                f"\nwrote {out}/metrics.json, {out}/table.md and figures ({res['wall_s']:.1f} s)\n\n"
            )
        if not all(m["stable"] for m in res["controllers"].values()):
            status = EXIT_FAILED
    return status


def _cmd_dbc(args: argparse.Namespace) -> int:
    from ndoarm import dbcgen

    if args.action == "generate":
        for path in dbcgen.write_all(args.dir):
            sys.stdout.write(f"wrote {path}\n")
        return EXIT_OK
    stale = dbcgen.check_all(args.dir)
    for path in stale:
        sys.stderr.write(
            f"ndoctl dbc check: {path} differs from the motor table (run: ndoctl dbc generate)\n"
        )
    return EXIT_FAILED if stale else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ndoctl", description="Operate ndoarm: simulate, DBC tools.")
    sub = p.add_subparsers(dest="verb", required=True)

    s = sub.add_parser("simulate", help="offline closed-loop comparison of the controllers (no CAN)")
    s.add_argument("--scenario", default="paper-sim", help="paper-sim, platform, or a config file path")
    s.add_argument(
        "--controller", default="all", help="all, paper, or a comma list (ndo-bgftsmc,bgftsmc,...)"
    )
    s.add_argument("--mode", default="sampled", choices=["continuous", "sampled", "both"])
    s.add_argument("--out", default="out/simulate", help="output directory")
    s.add_argument("--disturbance-step", action="store_true", help="add the scenario's external torque step")
    s.add_argument("--jobs", type=int, default=None, help="parallel processes (default: one per core)")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    s.add_argument("--json", action="store_true", help="print metrics as JSON instead of the table")
    s.set_defaults(func=_cmd_simulate)

    d = sub.add_parser("dbc", help="generate or check the DBC files from the motor table")
    d.add_argument("action", choices=["generate", "check"])
    d.add_argument("--dir", default="dbc", help="directory of the DBC files")
    d.set_defaults(func=_cmd_dbc)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
