"""ndod: the control daemon. ``ndod --config FILE [--bus CHANNEL] [--socket PATH] [--pacing clock|replies]``

Runs the 1 kHz loop in the main thread, the control socket in a thread, and, with a config whose
``sim.embedded`` is true (configs/sim.yaml), the simulated arm in a thread on python-can's virtual bus.
Under systemd (Type=notify): READY=1 once every motor has answered, WATCHDOG=1 from the loop itself,
STATUS= on each state change. SIGTERM / SIGINT: zero torque, exit motor mode, then exit.

Exit codes: 0 clean stop, 2 bad config or arguments, 3 bus error, 4 control socket in use or refused,
5 another controller is already commanding these motors on this bus.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import can

from ndoarm.bus import Bus
from ndoarm.config import ConfigError, check_keys, load_yaml, section
from ndoarm.daemon import Daemon, DaemonConfig, RequestError, load_config
from ndoarm.dbcgen import codec_for_config
from ndoarm.ipc import IpcError, Server
from ndoarm.logs import setup as setup_logs
from ndoarm.safety import State
from ndoarm.sdnotify import Notifier
from ndoarm.trajectory import TrajectoryError


def default_socket(channel: str) -> Path:
    """$RUNTIME_DIRECTORY/ndod.sock under systemd; else /run/ndod/CHANNEL.sock for root, else
    $XDG_RUNTIME_DIR/ndod/CHANNEL.sock (or /tmp/ndod-UID/CHANNEL.sock)."""
    rd = os.environ.get("RUNTIME_DIRECTORY")
    if rd:
        return Path(rd.split(":")[0]) / "ndod.sock"
    if os.getuid() == 0:
        return Path("/run/ndod") / f"{channel}.sock"
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    return (Path(xdg) / "ndod" if xdg else Path(f"/tmp/ndod-{os.getuid()}")) / f"{channel}.sock"


def ipc_settings(config_path: Path, channel: str) -> tuple[Path, str | None]:
    d = section(load_yaml(config_path).get("ipc"), "ipc", required=False)
    check_keys(d, "ipc", {"socket", "group"})
    sock = d.get("socket")
    group = d.get("group")
    if sock is not None and not isinstance(sock, str):
        raise ConfigError("ipc.socket", f"expected a path, got {sock!r}")
    if group is not None and not isinstance(group, str):
        raise ConfigError("ipc.group", f"expected a group name, got {group!r}")
    return (Path(sock) if sock else default_socket(channel)), group


def make_handler(d: Daemon) -> Any:
    def handle(cmd: str, args: dict[str, Any]) -> Any:
        try:
            if cmd == "ping":
                return {"pong": True, "pid": os.getpid()}
            if cmd == "status":
                return d.status()
            if cmd == "stats":
                return d.stats_summary()
            if cmd == "list":
                return d.list_trajectories()
            if cmd == "enable":
                return d.enable()
            if cmd == "disable":
                return d.disable()
            if cmd == "start":
                return d.start(args.get("trajectory", "paper"))
            if cmd == "stop":
                return d.stop_motion()
            if cmd == "estop":
                return d.estop()
            if cmd == "reset":
                return d.reset()
            if cmd == "load":
                return d.load(args["path"], args.get("name"))
            if cmd == "record_start":
                return d.record_start(args["path"])
            if cmd == "record_stop":
                return d.record_stop()
        except RequestError as exc:
            raise IpcError(exc.code, exc.message) from None
        except TrajectoryError as exc:
            raise IpcError("invalid_trajectory", str(exc)) from None
        except (RuntimeError, OSError) as exc:
            raise IpcError("failed", str(exc)) from None
        raise IpcError("unknown_command", cmd)

    return handle


class SystemdHooks:
    """READY once motors answer, WATCHDOG from the loop after healthy cycles, STATUS on state changes."""

    def __init__(self, notifier: Notifier, clock: Any = time.monotonic) -> None:
        self.n = notifier
        self.clock = clock
        self.ready = False
        self.last_ping = -1e9
        self.state: State | None = None

    def __call__(self, d: Daemon) -> None:
        if not self.ready and all(d.have):
            self.ready = True
            self.n.ready(f"motors answering; state {d.state.name}")
        if d.state != self.state:
            self.state = d.state
            self.n.status(f"state {d.state.name}" + (f": {d.fault_reason}" if d.fault_reason else ""))
        iv = self.n.watchdog_interval_s
        if iv is not None and self.ready:
            now = self.clock()
            # healthy: the motors have answered, this cycle ran (the hook is called by the loop itself)
            # and it did not overrun
            if now - self.last_ping >= iv and d.compute < d.T:
                self.last_ping = now
                self.n.watchdog()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ndod", description="ndoarm control daemon")
    p.add_argument(
        "--config",
        default="sim",
        help="config file or shipped name (default: sim, the embedded simulated arm)",
    )
    p.add_argument("--bus", help="CAN channel (overrides bus.channel; the unit template passes %%i)")
    p.add_argument("--interface", help="python-can interface (overrides bus.interface)")
    p.add_argument("--socket", help="control socket path (overrides ipc.socket)")
    p.add_argument("--pacing", choices=["clock", "replies"], help="overrides timing.pacing")
    p.add_argument(
        "--listen-s", type=float, default=0.2, help="listen this long for another controller first"
    )
    p.add_argument("--log-level", default="info")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    log = setup_logs(args.log_level)
    try:
        cfg: DaemonConfig = load_config(args.config)
        bus_cfg = cfg.bus
        if args.bus or args.interface:
            bus_cfg = replace(
                bus_cfg, channel=args.bus or bus_cfg.channel, interface=args.interface or bus_cfg.interface
            )
            cfg = replace(cfg, bus=bus_cfg)
        sock_path, group = ipc_settings(cfg.path, bus_cfg.channel)
        if args.socket:
            sock_path = Path(args.socket)
        codec = codec_for_config(cfg.path, cfg.joints)
    except (ConfigError, ValueError, KeyError) as exc:
        log.error("config_error", error=str(exc))
        return 2
    lo, hi, _ = cfg.observer_eigenvalues
    log.info(
        "config",
        path=str(cfg.path),
        controller=cfg.controller.name,
        rate_hz=cfg.controller.rate_hz,
        observer_eigenvalues_per_s=[round(lo, 1), round(hi, 1)],
        observer_lambda_T_max=round(hi * cfg.controller.period, 3),
    )
    sim_parts: list[Any] = []
    try:
        if cfg.sim is not None:
            if bus_cfg.interface != "virtual":
                log.error("config_error", error="sim.embedded needs bus.interface: virtual")
                return 2
            from ndoarm.sim.server import SimArm

            sim_bus = can.Bus(interface="virtual", channel=bus_cfg.channel)
            sim = SimArm(
                cfg.arm, cfg.joints, codec_for_config(cfg.path, cfg.joints), cfg.sim, sim_bus, log=log
            )
            stop_sim = threading.Event()
            th = threading.Thread(target=sim.serve_forever, args=(stop_sim,), name="simarm", daemon=True)
            th.start()
            sim_parts = [sim_bus, stop_sim, th]
            log.info("embedded_simarm", pace=cfg.sim.pace)
        bus = Bus.open(bus_cfg.interface, bus_cfg.channel, bus_cfg.bitrate)
        cmd_ids = {j.can_id for j in cfg.joints}
        other = bus.foreign_commands(cmd_ids, args.listen_s)
        if other is not None:
            log.error(
                "another_controller",
                channel=bus_cfg.channel,
                can_id=hex(other),
                error=f"someone else commands motor id {other:#x} on {bus_cfg.channel}; refusing to start",
            )
            bus.shutdown()
            return 5
        bus.only({j.reply_id for j in cfg.joints})
    except (can.CanError, OSError, ValueError) as exc:
        log.error("bus_error", interface=bus_cfg.interface, channel=bus_cfg.channel, error=str(exc))
        return 3
    try:
        d = Daemon(cfg, bus, codec, log, pacing=args.pacing)
    except TrajectoryError as exc:
        log.error("config_error", error=f"the built-in paper trajectory does not fit this config: {exc}")
        bus.shutdown()
        return 2
    server = Server(sock_path, make_handler(d), group=group, log=log)
    try:
        server.start()
    except (IpcError, OSError) as exc:
        log.error("ipc_error", path=str(sock_path), error=str(exc))
        bus.shutdown()
        return 4
    notifier = Notifier()
    d.on_cycle = SystemdHooks(notifier)

    def on_signal(signum: int, _frame: Any) -> None:
        log.info("signal", signal=signal.Signals(signum).name)
        d.request_shutdown()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        d.run()
    finally:
        notifier.stopping()
        server.stop()
        bus.shutdown()
        if sim_parts:
            sim_bus, stop_sim, th = sim_parts
            stop_sim.set()
            th.join(2)
            sim_bus.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
