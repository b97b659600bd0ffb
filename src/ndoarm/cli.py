"""ndoctl: the operator's command line.

Daemon verbs (over the control socket): status, enable, disable, start [TRAJECTORY], stop, estop, reset,
load FILE [--name N], list, stats, record start FILE | stop | run FILE [--duration S]. Local verbs:
plot FILE, simulate, dbc. ndoctl reads trajectory files and writes recordings itself, as its user.
Human tables by default, ``--json`` for scripts.

Exit codes: 0 ok; 1 the daemon refused (wrong state, not permitted now) or a run failed its checks;
2 bad input (arguments, config, trajectory file, a bound); 3 no daemon (not running, timeout); 4 permission
denied, or the socket's server or directory is not trusted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_NO_DAEMON = 3
EXIT_PERMISSION = 4

_EXIT_FOR_CODE = {
    "bad_request": EXIT_USAGE,
    "bad_argument": EXIT_USAGE,
    "bad_json": EXIT_USAGE,
    "unknown_command": EXIT_USAGE,
    "too_long": EXIT_USAGE,
    "invalid_trajectory": EXIT_USAGE,
    "unknown_trajectory": EXIT_USAGE,
    "no_daemon": EXIT_NO_DAEMON,
    "timeout": EXIT_NO_DAEMON,
    "not_running": EXIT_NO_DAEMON,
    "permission_denied": EXIT_PERMISSION,
    "untrusted_server": EXIT_PERMISSION,
    "unsafe_dir": EXIT_PERMISSION,
    "limit": EXIT_USAGE,
}


def _out(s: str = "") -> None:
    sys.stdout.write(s + "\n")


def _err(s: str) -> None:
    sys.stderr.write(s + "\n")


def _f(x: Any, fmt: str) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        width = "".join(ch for ch in fmt.split(".")[0] if ch.isdigit())
        return format("-", f">{width}" if width else "")
    return format(x, fmt)


# --- daemon verbs ------------------------------------------------------------------------------------


def _socket_path(args: argparse.Namespace) -> Path:
    if args.socket:
        return Path(args.socket)
    if os.environ.get("NDOD_SOCKET"):
        return Path(os.environ["NDOD_SOCKET"])
    from ndoarm.config import load_yaml, resolve_config
    from ndoarm.ndod import ipc_settings
    from ndoarm.sim.config import parse_bus

    path = resolve_config(args.config)
    channel = args.bus or parse_bus(load_yaml(path).get("bus")).channel
    return ipc_settings(path, channel)[0]


def _human(verb: str, res: Any, args: argparse.Namespace) -> None:
    if verb == "status":
        _out(
            f"state {res['state']}" + (f" ({res['fault']})" if res["fault"] else "")
            + f"   t {res['t']:.3f} s   pacing {res['pacing']}   controller {res['controller']}"
            + (f"   trajectory {res['trajectory']}" if res["trajectory"] else "")
            + (f"   recording streams {res['recording_streams']}" if res.get("recording_streams") else "")
        )  # fmt: skip
        heads = f"{'q (rad)':>10} {'qd (rad/s)':>11} {'tau (N m)':>10} {'age':>5} {'fault':>6} {'temp':>6}"
        _out(f"{'joint':<10} {heads}")
        for j in res["joints"]:
            _out(
                f"{j['name']:<10} {_f(j['q'], '10.4f')} {_f(j['qd'], '11.4f')} {_f(j['tau'], '10.3f')} "
                f"{_f(j['reply_age_cycles'], '5d')} {j['fault']:>#6x} {_f(j['temperature'], '6.0f')}"
            )
    elif verb == "list":
        _out(f"{'trajectory':<20} {'duration (s)':>12} {'samples':>9}")
        for t in res:
            _out(f"{t['name']:<20} {t['duration_s']:>12.3f} {t['samples']:>9d}")
    elif verb == "stats":
        la, co = res["lateness"], res["compute"]
        rate = f"   rate {res['achieved_rate_hz']:.1f} Hz" if res.get("achieved_rate_hz") else ""
        _out(f"cycles {res['cycles']}   overruns {res['overruns']}   skipped {res['skipped_cycles']}{rate}")
        if res.get("pacing") == "replies":
            _out(
                "(replies pacing: cycles wait for the motors' replies, there are no deadlines to be late for)"
            )
        _out(f"{'':<10} {'median us':>10} {'p99 us':>10} {'p99.9 us':>10} {'max us':>10}")
        for name, x in (("lateness", la), ("compute", co)):
            _out(
                f"{name:<10} {_f(x['median_us'], '10.1f')} {_f(x['p99_us'], '10.1f')} "
                f"{_f(x['p999_us'], '10.1f')} {_f(x['max_us'], '10.1f')}"
            )
        _out(f"clamped (safety / codec): {res['clamped']['safety']} / {res['clamped']['codec']}")
        rej = {k: v for k, v in res["rejected_frames"].items() if v}
        _out(f"rejected frames: {rej or 'none'}   motor fault replies: {res['motor_fault_replies']}")
        _out(f"faults: {res['faults']}   bus: {res['bus']}")
    elif verb == "load":
        _out(f"loaded {res['name']}: {res['duration_s']:.3f} s, {res['samples']} samples at the loop rate")
    elif verb == "record_start":
        _out(f"recording to {res['path']}")
    elif verb in ("record_stop", "record_run"):
        _out(f"wrote {res['rows']} rows to {res['path']}" + (f" (lost {res['lost']})" if res["lost"] else ""))
    else:
        extra = {k: v for k, v in res.items() if k != "state"} if isinstance(res, dict) else {}
        _out(
            f"state {res.get('state', '?')}"
            + ("   " + "   ".join(f"{k} {v}" for k, v in extra.items()) if extra else "")
        )


def _read_trajectory(p: Path, name: str | None) -> dict[str, Any]:
    """Read a waypoint file as the user running ndoctl (ndod opens no path a client names)."""
    from ndoarm.daemon.plans import waypoints_to_request
    from ndoarm.trajectory import TrajectoryError, load_waypoints

    if p.exists() and not p.is_file():
        raise TrajectoryError(f"{p}: not a regular file")
    return {"name": name or p.stem, **waypoints_to_request(load_waypoints(p))}


def _record(verb: str, args: argparse.Namespace, path: Path) -> Any:
    from ndoarm import recording
    from ndoarm.ipc import IpcError

    if args.action == "stop":
        if args.file:
            raise IpcError("bad_argument", "record stop takes no FILE")
        return recording.stop_background(path)
    if not args.file:
        raise IpcError("bad_argument", f"record {args.action}: needs FILE")
    out = Path(args.file).resolve()
    if args.action == "start":
        return recording.start_background(path, out)
    done = Path(args.done) if args.done else None
    return recording.run_foreground(path, out, args.duration, done)


def _cmd_daemon(args: argparse.Namespace) -> int:
    from ndoarm.config import ConfigError
    from ndoarm.ipc import Client, IpcError
    from ndoarm.trajectory import TrajectoryError

    verb = args.verb
    call_args: dict[str, Any] = {}
    try:
        if verb == "start" and args.trajectory:
            call_args["trajectory"] = args.trajectory
        elif verb == "load":
            call_args = _read_trajectory(Path(args.file), args.name)
        path = _socket_path(args)
        if verb == "record":
            verb = f"record_{args.action}"
            res = _record(verb, args, path)
        else:
            with Client(path, timeout=args.timeout) as c:
                res = c.call(verb, **call_args)
    except TrajectoryError as exc:
        if args.json:
            _out(json.dumps({"ok": False, "error": {"code": "invalid_trajectory", "message": str(exc)}}))
        else:
            _err(f"ndoctl {args.verb}: {exc}")
        return EXIT_USAGE
    except ConfigError as exc:
        _err(f"ndoctl {args.verb}: config error: {exc}")
        return EXIT_USAGE
    except IpcError as exc:
        code = _EXIT_FOR_CODE.get(exc.code, EXIT_FAILED)
        if args.json:
            _out(json.dumps({"ok": False, "error": {"code": exc.code, "message": exc.message}}))
        else:
            _err(f"ndoctl {args.verb}: {exc.message} [{exc.code}]")
        return code
    if args.json:
        _out(json.dumps({"ok": True, "result": res}))
    else:
        _human(verb, res, args)
    return EXIT_OK


# --- local verbs -------------------------------------------------------------------------------------


def _cmd_plot(args: argparse.Namespace) -> int:
    from ndoarm.telemetry import plot_recording

    try:
        files = plot_recording(args.file, args.out or Path(args.file).with_suffix(""))
    except (OSError, ValueError) as exc:
        _err(f"ndoctl plot: {args.file}: {exc}")
        return EXIT_USAGE
    if args.json:
        _out(json.dumps({"ok": True, "result": [str(f) for f in files]}))
    else:
        for f in files:
            _out(f"wrote {f}")
    return EXIT_OK


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ndoarm.config import ConfigError
    from ndoarm.offline import MODES, default_controllers, run_comparison, stderr_progress

    try:
        names = default_controllers(args.controller)
    except ValueError as exc:
        _err(f"ndoctl simulate: {exc}")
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
        if not all(m["stable"] for m in res["controllers"].values()):
            status = EXIT_FAILED
    return status


def _cmd_dbc(args: argparse.Namespace) -> int:
    from ndoarm import dbcgen

    if args.action == "generate":
        for path in dbcgen.write_all(args.dir):
            _out(f"wrote {path}")
        return EXIT_OK
    stale = dbcgen.check_all(args.dir)
    for path in stale:
        _err(f"ndoctl dbc check: {path} differs from the motor table (run: ndoctl dbc generate)")
    return EXIT_FAILED if stale else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--json", action="store_true", help="machine-readable output")
    daemon = argparse.ArgumentParser(add_help=False)
    daemon.add_argument("--socket", help="control socket (default: $NDOD_SOCKET, else from --config)")
    daemon.add_argument(
        "--config", default="sim", help="the daemon's config, to find its socket (default: sim)"
    )
    daemon.add_argument("--bus", help="the daemon's CAN channel, if it was started with --bus")
    daemon.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the daemon")

    p = argparse.ArgumentParser(
        prog="ndoctl", description="Operate ndod, simulate offline, generate DBC files."
    )
    sub = p.add_subparsers(dest="verb", required=True)
    for verb, help_ in (
        ("status", "state, joints, reply ages"),
        ("enable", "enter motor mode and hold the current position (IDLE -> HOLD)"),
        ("disable", "zero torque and exit motor mode (-> IDLE)"),
        ("stop", "smooth stop of the running trajectory (-> HOLD)"),
        ("estop", "zero torque and exit motor mode in the next cycle (-> FAULT)"),
        ("reset", "clear a FAULT (-> IDLE)"),
        ("list", "trajectories loaded in the daemon"),
        ("stats", "loop timing and counters"),
    ):
        s = sub.add_parser(verb, help=help_, parents=[common, daemon])
        s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "start", help="approach and run a trajectory (HOLD -> RUNNING)", parents=[common, daemon]
    )
    s.add_argument("trajectory", nargs="?", help="a loaded trajectory (default: paper)")
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "load", help="validate a CSV / YAML waypoint file and store it", parents=[common, daemon]
    )
    s.add_argument("file")
    s.add_argument("--name", help="store under this name (default: the file's stem)")
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "record",
        help="record telemetry to a CSV file (written by ndoctl: start in the background, stop, or run"
        " in the foreground until Ctrl-C / --duration)",
        parents=[common, daemon],
    )
    s.add_argument("action", choices=["start", "stop", "run"])
    s.add_argument("file", nargs="?")
    s.add_argument("--duration", type=float, help="run: stop after this many seconds")
    s.add_argument("--done", help=argparse.SUPPRESS)  # run: write the result here (record start's child)
    s.set_defaults(func=_cmd_daemon)

    s = sub.add_parser("plot", help="PNG plots of a telemetry recording", parents=[common])
    s.add_argument("file")
    s.add_argument("--out", help="output directory (default: FILE without its suffix)")
    s.set_defaults(func=_cmd_plot)

    s = sub.add_parser(
        "simulate", help="offline closed-loop comparison of the controllers (no CAN)", parents=[common]
    )
    s.add_argument("--scenario", default="paper-sim", help="paper-sim, platform, or a config file path")
    s.add_argument(
        "--controller", default="all", help="all, paper, or a comma list (ndo-bgftsmc,bgftsmc,...)"
    )
    s.add_argument("--mode", default="sampled", choices=["continuous", "sampled", "both"])
    s.add_argument("--out", default="out/simulate", help="output directory")
    s.add_argument("--disturbance-step", action="store_true", help="add the scenario's external torque step")
    s.add_argument("--jobs", type=int, default=None, help="parallel processes (default: one per core)")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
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
