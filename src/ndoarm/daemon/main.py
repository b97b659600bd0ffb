"""ndod: the control daemon. ``ndod --config FILE [--bus CHANNEL] [--socket PATH] [--pacing clock|replies]``

Two processes: the 1 kHz loop in the main process (with, for a config whose ``sim.embedded`` is true, the
simulated arm answering inside its bus's send), and the service process it forks (the control socket,
trajectory loading, plan building, recording streams; docs/architecture.md). Under systemd
(Type=notify): READY=1 once every motor has answered, WATCHDOG=1 from the loop itself, STATUS= on each
state change. SIGTERM, SIGINT, SIGHUP, SIGQUIT, an exception escaping the loop, and interpreter exit all
end with zero torque, then exit motor mode, for every joint that may be enabled.

Exit codes: 0 clean stop, 1 the loop crashed (after zero torque and exit frames), 2 bad config or
arguments, 3 bus error, 4 control socket in use, refused or in an unsafe directory, 5 another controller
is already commanding these motors on this bus, 6 the service process died (after a FAULT), 7 a real-time
grant that ``timing.rt.required`` asks for is missing (no READY; the log names the limit to raise).
"""

from __future__ import annotations

import argparse
import atexit
import multiprocessing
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
from ndoarm.config import ConfigError
from ndoarm.daemon import Daemon, DaemonConfig, load_config
from ndoarm.daemon.calstore import calibration_path, persist_forever, state_dir
from ndoarm.daemon.calstore import load as load_calibration
from ndoarm.daemon.gains import gains_path, load_saved
from ndoarm.daemon.link import LoopLink, ServiceLink
from ndoarm.daemon.outlets import start_outlets
from ndoarm.daemon.realtime import RealtimeNotGrantedError
from ndoarm.daemon.safety import State
from ndoarm.daemon.sdnotify import Notifier
from ndoarm.daemon.server import Server
from ndoarm.daemon.service import Handler, serve
from ndoarm.ipc import IpcError
from ndoarm.ipc.settings import ipc_settings
from ndoarm.logs import setup as setup_logs
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.telemetry import Ring
from ndoarm.trajectory import TrajectoryError

SHUTDOWN_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT)
EMBEDDED_TRUTH_ROWS = 60_000  # ground-truth rows the embedded arm keeps (the last minute)
# with --ground-truth, the last 5 minutes (CHOSEN: a demo or a short experiment; memory grows with the run)
GROUND_TRUTH_ROWS = 300_000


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
            # and it did not overrun (an embedded simulated arm's time counts: it is the cycle's too)
            if now - self.last_ping >= iv and d.compute + d.arm < d.T:
                self.last_ping = now
                self.n.watchdog()


def install_shutdown_signals(d: Daemon, log: Any) -> None:
    """Every signal Python can catch that would end the process ends the loop the safe way instead."""

    def on_signal(signum: int, _frame: Any) -> None:
        name = signal.Signals(signum).name
        d.request_shutdown(why=f"signal {name}")  # reentrant: a queue put, the loop does the rest
        log.info("signal", signal=name)

    for sig in SHUTDOWN_SIGNALS:
        signal.signal(sig, on_signal)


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
    p.add_argument(
        "--state-dir",
        help="where the calibration persists (default: $STATE_DIRECTORY, the unit's StateDirectory; else"
        " not persisted)",
    )
    p.add_argument(
        "--ground-truth",
        metavar="FILE",
        help="the embedded simulated arm only: write its ground truth (true q, qd, torques, disturbances per"
        " period, as ndo-simarm --ground-truth) to this CSV on exit (the last 5 minutes)",
    )
    p.add_argument("--log-level", default="info")
    return p


def _open_bus(cfg: DaemonConfig, log: Any, truth_rows: int = EMBEDDED_TRUTH_ROWS) -> Bus:
    b = cfg.bus
    if cfg.sim is None:
        return Bus.open(b.interface, b.channel, b.bitrate, fast_path=b.fast_path)
    if b.interface != "virtual":
        raise ConfigError("sim.embedded", "needs bus.interface: virtual")
    from ndoarm.sim.embedded import EmbeddedBus
    from ndoarm.sim.server import SimArm

    def make_arm(arm_bus: can.BusABC) -> SimArm:
        codec = codec_for_config(cfg.path, cfg.joints)
        return SimArm(cfg.arm, cfg.joints, codec, cfg.sim, arm_bus, log=log, truth_limit=truth_rows)

    log.info("embedded_simarm", pace=cfg.sim.pace, answers="inside the daemon's send")
    return EmbeddedBus(b.channel, make_arm)


def _fork_service(d: Daemon, server: Server, log: Any, cal_path: Path | None, sdir: Path | None) -> int:
    """Fork the service process (before any thread exists); the loop keeps its end of the pipes."""
    ctrl_loop, ctrl_svc = multiprocessing.Pipe(duplex=True)
    bulk_rx, bulk_tx = multiprocessing.Pipe(duplex=False)
    main_pid = os.getpid()
    pid = os.fork()
    if pid == 0:  # the service process
        try:
            ctrl_loop.close()
            bulk_rx.close()
            link = ServiceLink(ctrl_svc, bulk_tx, on_lost=lambda: server.stop(unlink=False))
            handler = Handler(d.store, link, d.ring, main_pid, d.cfg, sdir)
            start_outlets(d.cfg, d.ring, handler, server.stopped, log)
            server.handler = handler
            if cal_path is not None:
                threading.Thread(
                    target=persist_forever,
                    args=(lambda: link.snapshot("status"), cal_path, log, server.stopped),
                    daemon=True,
                ).start()
            serve(server, handler, log)
        finally:
            os._exit(0)
    ctrl_svc.close()
    bulk_tx.close()
    assert server.sock is not None
    server.sock.close()  # the service process accepts; the loop's copy would only keep it open
    d.link = LoopLink(ctrl_loop, bulk_rx)
    log.info("service_forked", pid=pid)
    return pid


def load_state(
    sdir: Path | None, cfg: DaemonConfig, channel: str, log: Any
) -> tuple[DaemonConfig, list[dict[str, Any]] | None, Path | None]:
    """The start-up reading of the state directory: (the config with the saved gains over its
    controller section, the stored calibration, the calibration's path). A bad file is logged and set
    aside by its reader (daemon/statefile.py): ndod then starts uncalibrated, or with its config's
    gains; nothing here can stop or block the start."""
    if sdir is None:
        log.warning("calibration_not_persisted", why="no --state-dir and no $STATE_DIRECTORY")
        return cfg, None, None
    cal_path = calibration_path(sdir, channel)
    stored = load_calibration(cal_path, [j.name for j in cfg.joints], log)
    gpath = gains_path(sdir, channel)
    saved = load_saved(gpath, cfg.controller, log)
    if saved is not None:
        tl = tuple(min(a, b) for a, b in zip(saved.torque_limit, cfg.safety.torque_limit, strict=True))
        cfg = replace(cfg, controller=replace(saved, torque_limit=tl))
        log.info("gains_loaded", path=str(gpath))
    return cfg, stored, cal_path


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
        if args.ground_truth and cfg.sim is None:
            raise ConfigError("--ground-truth", "needs the embedded simulated arm (sim.embedded: true)")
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
    try:
        bus = _open_bus(cfg, log, GROUND_TRUTH_ROWS if args.ground_truth else EMBEDDED_TRUTH_ROWS)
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
    except ConfigError as exc:
        log.error("config_error", error=str(exc))
        return 2
    except (can.CanError, OSError, ValueError) as exc:
        log.error("bus_error", interface=bus_cfg.interface, channel=bus_cfg.channel, error=str(exc))
        return 3
    sdir = state_dir(args.state_dir)
    cfg, stored, cal_path = load_state(sdir, cfg, bus_cfg.channel, log)
    try:
        d = Daemon(
            cfg,
            bus,
            codec,
            log,
            pacing=args.pacing,
            ring=Ring(cfg.ring_size, shared=True),
            stored_calibration=stored,
        )
    except TrajectoryError as exc:
        log.error("config_error", error=f"the built-in paper trajectory does not fit this config: {exc}")
        bus.shutdown()
        return 2
    server = Server(sock_path, lambda c, a: None, group=group, log=log)
    try:
        server.bind()
    except (IpcError, OSError) as exc:
        log.error("ipc_error", path=str(sock_path), error=str(exc))
        bus.shutdown()
        return 4
    child = _fork_service(d, server, log, cal_path, sdir)
    notifier = Notifier()
    d.on_cycle = SystemdHooks(notifier)
    install_shutdown_signals(d, log)
    atexit.register(d.final_frames)  # idempotent: a no-op once the loop has sent them
    try:
        d.run()
    except RealtimeNotGrantedError as exc:
        log.error("rt_required", error=f"not starting: {exc}")
        return 7
    except Exception:
        log.exception("loop_crashed")
        return 1
    finally:
        notifier.stopping()
        d.link.ctrl.close()  # the service process sees the pipe close and exits
        d.link.bulk.close()
        _reap(child)
        server.stop()
        if args.ground_truth:
            _write_truth(bus, args.ground_truth, log)
        bus.shutdown()
    return d.exit_code


def _write_truth(bus: Any, path: str, log: Any) -> None:
    """The embedded arm's ground truth to ``path`` (ndod is stopping; a failure is logged, not raised)."""
    try:
        log.info("ground_truth_written", path=str(bus.arm.write_truth(path)), rows=len(bus.arm.truth))
    except OSError as exc:
        log.error("ground_truth_not_written", path=path, error=str(exc))


def _reap(pid: int, timeout: float = 2.0) -> None:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        done, _ = os.waitpid(pid, os.WNOHANG)
        if done:
            return
        time.sleep(0.01)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)


if __name__ == "__main__":
    sys.exit(main())
