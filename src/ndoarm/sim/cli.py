"""ndo-simarm --config FILE [--interface I --channel C] [--pace realtime|lockstep] [--ground-truth F]

Exit codes: 0 stopped cleanly (SIGTERM / SIGINT / --duration), 2 bad config or arguments, 3 bus error.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from dataclasses import replace
from pathlib import Path

import can

from ndoarm.config import ConfigError, load_yaml, resolve_config
from ndoarm.control.params import parse_arm
from ndoarm.logs import setup as setup_logs
from ndoarm.motor import parse_joints
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.sim.config import parse_bus, parse_sim
from ndoarm.sim.server import SimArm


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="ndo-simarm", description="Simulated 3-link arm with MIT-mode motors on a CAN bus"
    )
    p.add_argument("--config", required=True, help="config file (or shipped name: platform, paper-sim)")
    p.add_argument("--interface", help="python-can interface (default: the config's bus.interface)")
    p.add_argument("--channel", help="bus channel, e.g. vcan0 (default: the config's bus.channel)")
    p.add_argument("--pace", choices=["realtime", "lockstep"], help="override sim.pace")
    p.add_argument("--dbc", help="DBC file (default: the config's, else dbc/<config>.dbc)")
    p.add_argument("--ground-truth", help="write true states and disturbances to this CSV on exit")
    p.add_argument("--duration", type=float, help="stop after this much simulated time (s)")
    p.add_argument(
        "--drop-probability", type=float, help="drop each reply with this probability (all joints)"
    )
    p.add_argument("--silent-joint", type=int, choices=[0, 1, 2], help="this joint never answers")
    p.add_argument("--log-level", default="info")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    log = setup_logs(args.log_level)
    try:
        path = resolve_config(args.config)
        d = load_yaml(path)
        arm = parse_arm(d.get("arm"))
        joints = parse_joints(d.get("joints"))
        bus_cfg = parse_bus(d.get("bus"))
        sim = parse_sim(d.get("sim"))
        if args.pace:
            sim = replace(sim, pace=args.pace)
        faults = sim.faults
        if args.drop_probability is not None:
            if not 0.0 <= args.drop_probability <= 1.0:
                raise ConfigError("--drop-probability", f"expected 0..1, got {args.drop_probability}")
            faults = replace(faults, drop_probability=(args.drop_probability,) * 3)
        if args.silent_joint is not None:
            from ndoarm.sim.config import JointEvent

            faults = replace(faults, silent=(*faults.silent, JointEvent(args.silent_joint, 0.0)))
        sim = replace(sim, faults=faults)
        codec = codec_for_config(Path(path), joints, args.dbc)
    except (ConfigError, ValueError, KeyError) as exc:
        log.error("config_error", error=str(exc))
        return 2
    interface = args.interface or bus_cfg.interface
    channel = args.channel or bus_cfg.channel
    try:
        bus = can.Bus(interface=interface, channel=channel, receive_own_messages=False)
    except (can.CanError, OSError, ValueError) as exc:
        log.error("bus_error", interface=interface, channel=channel, error=str(exc))
        return 3
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    arm_sim = SimArm(arm, joints, codec, sim, bus, log=log)
    log.info("simarm_started", config=str(path), interface=interface, channel=channel, pace=sim.pace)
    try:
        arm_sim.serve_forever(stop, duration=args.duration)
    except can.CanError as exc:
        log.error("bus_error", error=str(exc))
        return 3
    finally:
        bus.shutdown()
        if args.ground_truth:
            arm_sim.write_truth(args.ground_truth)
        log.info("simarm_stopped", t=arm_sim.now(), **arm_sim.counters)
    return 0


if __name__ == "__main__":
    sys.exit(main())
