"""ndoctl: the operator's command line.

Daemon verbs (over the control socket): status, enable, disable, start [TRAJECTORY], stop, estop, reset,
home [--joint J], zero --joint J [--pose Q] [--frame], clear-faults, watch [--rate HZ],
identify friction|ripple [--joint J] [--speeds V,V] [--band RAD] [--cycles N,N,N] [--out FILE],
gains show | set KEY=VALUE... [--save],
load FILE [--name N] [--replace], unload NAME, list, stats, record start FILE | stop | run FILE
[--duration S]. Local verbs: plot FILE, simulate, dbc, config check FILE | show [FILE] | schema
[--write]. ndoctl reads trajectory files and writes
recordings itself, as its user. Human tables by default, ``--json`` for scripts (every verb); the
global options (--json, --socket, --config, --bus, --timeout) go before or after the verb.

Exit codes: 0 ok; 1 the daemon refused (wrong state, not permitted now) or a run failed its checks;
2 bad input (arguments, config, trajectory file, a bound); 3 no daemon (not running, timeout); 4 permission
denied, or the socket's server or directory is not trusted. Output cut short by its reader (`| head`)
is not an error (0).
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Sequence

from ndoarm.cli.config_verbs import add_parser as add_config_parser
from ndoarm.cli.daemon_verbs import _cmd_daemon
from ndoarm.cli.local import _cmd_dbc, _cmd_plot, _cmd_simulate
from ndoarm.cli.output import EXIT_OK


def _global_options(common: argparse.ArgumentParser, daemon: argparse.ArgumentParser, top: bool) -> None:
    """The options every verb takes, before or after the verb: on the top-level parser with their
    defaults, on each verb's with none (a value given after the verb wins, one before it stays)."""

    def dft(v: object) -> object:
        return v if top else argparse.SUPPRESS

    common.add_argument("--json", action="store_true", default=dft(False), help="machine-readable output")
    daemon.add_argument(
        "--socket", default=dft(None), help="control socket (default: $NDOD_SOCKET, else from --config)"
    )
    daemon.add_argument(
        "--config", default=dft("sim"), help="the daemon's config, to find its socket (default: sim)"
    )
    daemon.add_argument(
        "--bus", default=dft(None), help="the daemon's CAN channel, if it was started with --bus"
    )
    daemon.add_argument(
        "--timeout", type=float, default=dft(10.0), help="seconds to wait for the daemon (default: 10)"
    )


def _floats(s: str) -> list[float]:
    try:
        v = [float(x) for x in s.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {s!r}") from None
    if not v or not all(x > 0 for x in v):
        raise argparse.ArgumentTypeError(f"expected positive speeds, got {s!r}")
    return v


def _nonneg(s: str) -> list[float]:
    try:
        v = [float(x) for x in s.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {s!r}") from None
    if not v or not all(x >= 0 for x in v):
        raise argparse.ArgumentTypeError(f"expected numbers >= 0, got {s!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    daemon = argparse.ArgumentParser(add_help=False)
    _global_options(common, daemon, top=False)

    p = argparse.ArgumentParser(
        prog="ndoctl", description="Operate ndod, simulate offline, generate DBC files."
    )
    _global_options(p, p, top=True)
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
    s.add_argument("--replace", action="store_true", help="replace a trajectory of that name")
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "home",
        help="home the joints as configured (homing: absolute, band, stop, manual); stop joints move",
        parents=[common, daemon],
    )
    s.add_argument("--joint", type=int, action="append", choices=[0, 1, 2], help="only this joint")
    s.add_argument("--home-timeout", type=float, default=300.0, help="seconds to wait for the moves")
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "zero",
        help="the arm is held at a known pose: make a joint's angle that pose",
        parents=[common, daemon],
    )
    s.add_argument("--joint", type=int, required=True, choices=[0, 1, 2])
    s.add_argument("--pose", type=float, help="the joint's angle now, rad (default: homing.joints[i].pose)")
    s.add_argument(
        "--frame", action="store_true", help="send the motor's set-zero frame instead of storing an offset"
    )
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "clear-faults",
        help="clear the motors' latched faults, then re-check their replies",
        parents=[common, daemon],
    )
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "gains",
        help="show the controller's gains, or set KEY=VALUE ... (validated, bumpless; --save keeps them)",
        parents=[common, daemon],
    )
    s.add_argument("action", choices=["show", "set"])
    s.add_argument("assignments", nargs="*", metavar="KEY=VALUE", help="e.g. reaching.k2=[0.6,0.6,0.3]")
    s.add_argument("--save", action="store_true", help="also write them to ndod's state directory")
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "watch", help="a live view of the daemon in the terminal (Ctrl-C ends it)", parents=[common, daemon]
    )
    s.add_argument("--rate", type=float, default=10.0, help="refreshes per second (1..20, default 10)")
    s.add_argument("--duration", type=float, help="end after this many seconds")
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser("unload", help="forget a loaded trajectory", parents=[common, daemon])
    s.add_argument("name")
    s.set_defaults(func=_cmd_daemon)
    s = sub.add_parser(
        "record",
        help="record telemetry to FILE.csv, or FILE.mcap for Foxglove and PlotJuggler (written by ndoctl:"
        " start in the background, stop, or run in the foreground until Ctrl-C / --duration)",
        parents=[common, daemon],
    )
    s.add_argument("action", choices=["start", "stop", "run"])
    s.add_argument("file", nargs="?")
    s.add_argument("--duration", type=float, help="run: stop after this many seconds")
    s.add_argument(
        "--ros2",
        action="store_true",
        help="FILE.mcap as ROS 2 messages (CDR: sensor_msgs/JointState and the rows as"
        " std_msgs/Float64MultiArray), which ros2 bag play and Foxglove read",
    )
    s.add_argument("--done", help=argparse.SUPPRESS)  # run: write the result here (record start's child)
    s.set_defaults(func=_cmd_daemon)

    s = sub.add_parser(
        "identify",
        help="constant-velocity sweeps on the arm (enabled, HOLD): fit Coulomb and viscous friction,"
        " or the motors' torque ripple",
        parents=[common, daemon],
    )
    s.add_argument("what", choices=["friction", "ripple"])
    s.add_argument(
        "--cycles",
        type=_floats,
        help="ripple: its periods per joint revolution, 3 numbers (default: pole pairs x gear ratios)",
    )
    s.add_argument("--joint", type=int, action="append", choices=[0, 1, 2], help="only this joint")
    s.add_argument(
        "--speeds",
        type=_floats,
        default=None,
        help="rad/s, comma list (default friction 0.1,0.2,0.4,0.6; ripple: the speed at which the ripple"
        " passes at 2 Hz)",
    )
    s.add_argument("--band", type=float, default=1.2, help="rad swept around the current pose (default 1.2)")
    s.add_argument("--sweep-timeout", type=float, default=120.0, help="seconds one sweep may take")
    s.add_argument("--out", help="where the config fragment is saved (default WHAT-CONFIG.yaml)")
    s.set_defaults(func=_cmd_daemon)

    s = sub.add_parser("plot", help="PNG plots of a telemetry recording", parents=[common])
    s.add_argument("file")
    s.add_argument("--out", help="output directory (default: FILE without its suffix)")
    s.add_argument(
        "--truth",
        metavar="CSV",
        help="a simulated arm's ground truth (ndod / ndo-simarm --ground-truth): error.png shows"
        " q_true - q_ref beside each reply's error",
    )
    s.set_defaults(func=_cmd_plot)

    s = sub.add_parser(
        "simulate", help="offline closed-loop comparison of the controllers (no CAN)", parents=[common]
    )
    s.add_argument("--scenario", default="paper-sim", help="paper-sim, platform, or a config file path")
    s.add_argument(
        "--controller", default="all", help="all, paper, or a comma list (ndo-bgftsmc,bgftsmc,...)"
    )
    s.add_argument(
        "--mode",
        default="sampled",
        choices=["continuous", "sampled", "both"],
        help="sampled: the 1 kHz loop on quantized, one-period-old replies (the daemon's); continuous: the"
        " paper's setting, the controller in the plant's RK4 (default: sampled)",
    )
    s.add_argument("--out", default="out/simulate", help="output directory")
    s.add_argument("--disturbance-step", action="store_true", help="add the scenario's external torque step")
    s.add_argument("--jobs", type=int, default=None, help="parallel processes (default: one per core)")
    s.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    s.add_argument(
        "--sweep",
        action="store_true",
        help="robustness sweep: hbar, payload, friction, quantization (--scenario may be both)",
    )
    s.add_argument(
        "--executor", default="process", help="sweep: process (default), dask:local or dask:ADDRESS"
    )
    s.add_argument("--hbar", type=_floats, help="sweep: hbar values (default 0.8,0.9,1,1.1,1.2)")
    s.add_argument("--payload", type=_nonneg, help="sweep: payloads in kg (default 0,0.25,0.5)")
    s.add_argument("--friction", type=_floats, help="sweep: plant friction factors (default 0.7,1,1.3)")
    s.add_argument("--quantize", choices=["both", "on", "off"], default="both", help="sweep: feedback")
    s.add_argument("--duration", type=float, help="sweep: seconds of the trajectory (default: scenario's)")
    s.add_argument(
        "--imperfection",
        type=lambda v: [x.strip() for x in v.split(",") if x.strip()],
        help="sweep: also on imperfections, each at the worst of its range: nominal,static,ripple,payload,"
        "late,compliance,backlash (default nominal)",
    )
    s.add_argument(
        "--imperfections",
        action="store_true",
        help="a real arm's imperfections one at a time (static friction, ripple, payload, late replies,"
        " compliant joints)"
        " against the ablations (--scenario may be both; issue 26)",
    )
    s.set_defaults(func=_cmd_simulate)

    d = sub.add_parser("dbc", help="generate or check the DBC files from the motor table", parents=[common])
    d.add_argument("action", choices=["generate", "check"])
    d.add_argument("--dir", default="dbc", help="directory of the DBC files")
    d.set_defaults(func=_cmd_dbc)
    add_config_parser(sub, common)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except BrokenPipeError:
        # the reader went away (`ndoctl ... | head`): not an error of ours; no traceback at exit either
        import os
        import sys

        devnull = os.open(os.devnull, os.O_WRONLY)
        with contextlib.suppress(OSError, ValueError):
            os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK
