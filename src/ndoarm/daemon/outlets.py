"""The service process's optional outlets, each opt-in in the config and each on its own thread there
(never on the loop's interpreter): PlotJuggler's UDP stream (telemetry.live), ROS 2 over DDS (ros2:,
ros2/bridge.py) and the Foxglove WebSocket server (foxglove:, telemetry/foxglove.py). One that cannot
start is logged and shown in ``stats`` (its ``error``); ndod goes on without it, on its socket."""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

from ndoarm.telemetry import Ring

if TYPE_CHECKING:
    from ndoarm.daemon.config import DaemonConfig
    from ndoarm.daemon.service import Handler


def start_outlets(cfg: DaemonConfig, ring: Ring, handler: Handler, stop: threading.Event, log: Any) -> None:
    if cfg.live is not None:
        from ndoarm.telemetry.live import PlotJugglerStream

        handler.live = PlotJugglerStream(cfg.live, ring)
        handler.live.start(stop)
        log.info("telemetry_live", to=f"{cfg.live.host}:{cfg.live.port}", rate_hz=cfg.live.rate_hz)
    names = tuple(j.name for j in cfg.joints)
    if cfg.ros2 is not None:
        from ndoarm.daemon.streaming import check_setpoint
        from ndoarm.ros2.bridge import Ros2Bridge

        c, sf = cfg.ros2, cfg.safety

        def precheck(sp: dict[str, Any], hold_q: list[float]) -> None:  # a first setpoint, from the held pose
            q0 = (hold_q[0], hold_q[1], hold_q[2])
            check_setpoint(sp, q0, sf.position_limits, sf.velocity_limit, cfg.streaming.max_step)

        handler.ros2 = Ros2Bridge(c, handler, ring, names, log, precheck)
        if _started(handler.ros2, stop, "ros2", log):
            log.info(
                "ros2_started", domain_id=c.domain_id, interface=c.interface, joint_states=c.joint_states
            )
    if cfg.foxglove is not None:
        from ndoarm.telemetry.foxglove import FoxgloveStream

        f = cfg.foxglove
        handler.foxglove = FoxgloveStream(f, ring, cfg.arm, names, cfg.safety.position_limits)
        if _started(handler.foxglove, stop, "foxglove", log):
            log.info("foxglove_started", url=f"ws://{f.host}:{f.port}", rate_hz=f.rate_hz)


def _started(outlet: Any, stop: threading.Event, what: str, log: Any) -> bool:
    try:
        outlet.start(stop)
    except Exception as exc:  # no such interface, the port in use, the library missing: said, not fatal
        outlet.counters["error"] = f"{type(exc).__name__}: {exc}"
        log.error(f"{what}_failed", error=outlet.counters["error"])
        return False
    return True
