"""What ndod takes from ROS 2 (``ros2.commands: true``; off by default: DDS has no access control, so any
process that reaches the domain could drive the arm): /joint_commands as streamed setpoints,
JointTrajectory loaded and started, the Trigger services. Each input has its own thread and its own
wait, so a large trajectory never delays an e-stop; a thread survives any sample (an undecodable one
included: counted as ``undecodable``).

Every message is checked before it reaches the loop, and a refused one moves nothing:
- a setpoint by ``precheck`` (the stream's own check, daemon/streaming.py) before a stream is begun
  for it, so a bad first setpoint never leaves HOLD;
- setpoints go only into a stream this bridge began (never into a socket client's);
- velocities are ignored unless ``command_velocities`` (a velocity is extrapolated between setpoints);
- at most ``max_command_hz`` commands a second (a token bucket), the rest refused as ``rate``;
- a trajectory only in HOLD, so a refused one never replaces what is loaded.
A publisher that goes silent in mid-motion (a crashed node) would leave the arm far past its last
setpoint: the stream's target goes on at its velocity until the holdover. So the bridge lands its
stream: silent for LAND_INTERVALS of its command intervals (LAND_UNKNOWN_S after the first command), it
sends the last setpoint again at rest
(``streams_landed``), and the holdover then ends the stream there.
Refusals are counted by reason; the log gets at most LOG_PER_S of them a second (and the count it
left out), each reason cut to LOG_CHARS.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from ndoarm.ipc import IpcError
from ndoarm.ros2 import msgs
from ndoarm.ros2.config import Ros2Config

VERBS = ("enable", "disable", "stop", "estop", "reset")
TRAJECTORY_NAME = "ros2"  # the name a JointTrajectory is loaded under (replacing the previous one)
MAX_POINTS = 100_000  # a JointTrajectory's points at most (the socket's MAX_WAYPOINTS)
LOG_PER_S = 10  # CHOSEN: refusals logged a second at most
LOG_CHARS = 300  # CHOSEN: a logged reason's length at most
LAND_INTERVALS = 3.0  # CHOSEN: a stream silent this many of its command intervals is landed
LAND_MIN_S = 0.02  # CHOSEN: and never sooner than this (the stream's own holdover is 0.1 s)
LAND_UNKNOWN_S = 0.05  # CHOSEN: before the commands' interval is known (one command so far)


class BadMessageError(ValueError):
    """A message refused: ``reason`` is its counter's name."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class _Source:  # the handler's per-connection state (daemon/slots.py Session.values), for the topic
    def __init__(self) -> None:
        self.values: dict[str, Any] = {}


def in_order(names: list[str], values: list[float], joints: tuple[str, ...], what: str) -> list[float]:
    """A message's values in the config's joint order; BadMessageError naming what is wrong. Pure."""
    if sorted(names) != sorted(joints) or len(set(names)) != len(names):
        shown = names if len(names) <= 8 else [*names[:8], f"... ({len(names)})"]
        raise BadMessageError("names", f"{what}: joint names {shown} are not the arm's {list(joints)}")
    if len(values) != len(names):
        raise BadMessageError("shape", f"{what}: {len(values)} values for {len(names)} joints")
    at = {n: float(v) for n, v in zip(names, values, strict=True)}
    return [at[n] for n in joints]


class Inputs:
    def __init__(
        self,
        cfg: Ros2Config,
        handler: Any,
        joints: tuple[str, ...],
        counters: dict[str, Any],
        log: Any,
        precheck: Callable[[dict[str, Any], list[float]], None] | None = None,
    ) -> None:
        self.cfg, self.handler, self.joints, self.counters, self.log = cfg, handler, joints, counters, log
        self.precheck = precheck
        self.source = _Source()
        self.my_stream: int | None = None  # the handler's stream number of the stream this bridge began
        self.tokens, self.t_fill = float(cfg.max_command_hz), time.monotonic()
        self.log_window, self.logged, self.unlogged = 0.0, 0, 0
        self.lock = threading.Lock()
        self.last_cmd: tuple[float, list[float]] | None = None  # (monotonic time, q) of the last accepted
        self.interval = 0.0  # the commands' interval, smoothed
        self.landed = True

    # -- refusals -------------------------------------------------------------------------------------

    def refuse(self, reason: str, why: str) -> None:
        with self.lock:
            r = self.counters["refused"]
            r[reason] = r.get(reason, 0) + 1
            now = time.monotonic()
            if now - self.log_window >= 1.0:
                if self.unlogged:
                    self.log.warning("ros2_refused_unlogged", count=self.unlogged)
                self.log_window, self.logged, self.unlogged = now, 0, 0
            if self.logged >= LOG_PER_S:
                self.unlogged += 1
                return
            self.logged += 1
        self.log.warning("ros2_refused", reason=reason, why=why[:LOG_CHARS])

    def _admit(self) -> bool:
        """The token bucket: at most max_command_hz commands a second, bursts of as many."""
        now = time.monotonic()
        rate = self.cfg.max_command_hz
        self.tokens = min(rate, self.tokens + max(0.0, now - self.t_fill) * rate)
        self.t_fill = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True

    # -- the messages ---------------------------------------------------------------------------------

    def _mine(self) -> bool:
        """The stream running (or last begun) is the one this bridge began."""
        return self.my_stream is not None and getattr(self.handler, "sp_stream", None) == self.my_stream

    def command(self, m: msgs.JointState) -> None:
        """A /joint_commands message -> a setpoint; BadMessageError or IpcError when refused."""
        if not self._admit():
            raise BadMessageError("rate", f"joint_commands: more than {self.cfg.max_command_hz:g} a second")
        names = list(m.name)
        q = in_order(names, list(m.position), self.joints, "joint_commands position")
        sp: dict[str, Any] = {"q": q}
        if m.velocity and self.cfg.command_velocities:
            sp["qd"] = in_order(names, list(m.velocity), self.joints, "joint_commands velocity")
        st = self.handler("status", {})  # (a snapshot: at most 20 ms old)
        h = self.handler
        if st["state"] == "HOLD":
            if self.precheck is not None:  # before a stream is begun for it: a refused one never leaves HOLD
                try:
                    self.precheck(sp, list(st["hold_q"]))
                except ValueError as exc:
                    raise BadMessageError("setpoint", f"setpoint refused: {exc}") from None
            try:
                h("stream_begin", {})
            except IpcError as exc:  # our stream begun already (the snapshot older than it)? else refused
                if exc.code != "bad_state" or not self._mine():
                    raise
                h("setpoint", sp, self.source)
            else:
                self.my_stream = getattr(h, "sp_stream", None)
                try:
                    h("setpoint", sp, self.source)
                except IpcError:
                    h("stream_end", {})  # begun for this message alone: ended, the reference never moved
                    raise
        elif st["state"] == "STREAMING":
            if not self._mine():
                raise BadMessageError("state", "joint_commands: another client's stream is running")
            h("setpoint", sp, self.source)  # checked there: limits, step, state
        else:
            raise BadMessageError(
                "state", f"joint_commands: ndod is {st['state']}; streaming starts from HOLD"
            )
        self.counters["commands_accepted"] += 1
        now = time.monotonic()
        if self.last_cmd is not None and not self.landed:  # (a gap after a landing is a silence)
            gap = now - self.last_cmd[0]  # the first gap as it is, then smoothed (0.2)
            self.interval = gap if self.interval == 0.0 else self.interval + 0.2 * (gap - self.interval)
        self.last_cmd, self.landed = (now, q), False

    def land(self) -> None:
        """Our stream silent for LAND_INTERVALS of its intervals: its last setpoint again, at rest."""
        if self.landed or self.last_cmd is None:
            return
        t, q = self.last_cmd
        wait = LAND_UNKNOWN_S if self.interval == 0.0 else max(LAND_MIN_S, LAND_INTERVALS * self.interval)
        if time.monotonic() - t < wait:
            return
        self.landed = True
        if not self._mine():
            return
        try:
            self.handler("setpoint", {"q": q, "qd": [0.0, 0.0, 0.0]}, self.source)
            self.counters["streams_landed"] = self.counters.get("streams_landed", 0) + 1
        except IpcError:  # the stream over already (holdover, stop, fault): nothing to land
            pass

    def trajectory(self, m: msgs.JointTrajectory) -> None:
        """A JointTrajectory -> loaded as ``ros2`` (validated as a file is) and started, in HOLD only."""
        names = list(m.joint_names)
        pts = m.points
        if not pts or len(pts) > MAX_POINTS:
            raise BadMessageError("trajectory", f"joint_trajectory: {len(pts)} points (1..{MAX_POINTS})")
        st = self.handler("status", {})
        if st["state"] != "HOLD":  # before loading: a refused trajectory leaves what is loaded alone
            raise BadMessageError(
                "state", f"joint_trajectory: ndod is {st['state']}; a trajectory starts from HOLD"
            )
        if any(p.time_from_start.nanosec >= 1_000_000_000 for p in pts):
            raise BadMessageError("trajectory", "joint_trajectory: a time_from_start's nanosec >= 1e9")
        with_v = [bool(p.velocities) for p in pts]
        if any(with_v) and not all(with_v):
            raise BadMessageError("shape", "joint_trajectory: velocities on some points, not on all")
        req: dict[str, Any] = {
            "name": TRAJECTORY_NAME,
            "t": [msgs.seconds(p.time_from_start) for p in pts],
            "q": [
                in_order(names, list(p.positions), self.joints, f"point {i} positions")
                for i, p in enumerate(pts)
            ],
            "replace": True,
        }
        if all(with_v):
            req["qd"] = [in_order(names, list(p.velocities), self.joints, "velocities") for p in pts]
        self.handler("load", req)
        self.handler("start", {"trajectory": TRAJECTORY_NAME})
        self.counters["trajectories_started"] += 1

    def service(self, verb: str, rq: msgs.TriggerRequest) -> msgs.TriggerResponse:
        try:
            res = self.handler(verb, {})
            ok, message = True, f"{verb}: {res}"
        except IpcError as exc:
            ok, message = False, f"{verb} refused: {exc.code}: {exc.message}"
            self.refuse(verb, message)
        self.counters["services_answered"] += 1
        return msgs.TriggerResponse(rq.guid, rq.seq, ok, message)

    # -- the threads ----------------------------------------------------------------------------------

    def start(self, stop: threading.Event, participant: Any, r_cmd: Any, r_traj: Any, services: dict) -> None:
        def use(reader: Any, fn: Callable[[Any], None], reason: str) -> Callable[[], None]:
            return lambda: self._take(reader, fn, reason)

        def serve(verb: str, rd: Any, wr: Any) -> Callable[[], None]:
            return lambda: self._serve(verb, rd, wr)

        take_commands = use(r_cmd, self.command, "setpoint")

        def commands() -> None:
            take_commands()
            self.land()

        jobs = [("commands", r_cmd, commands)]
        jobs.append(("trajectory", r_traj, use(r_traj, self.trajectory, "trajectory")))
        jobs += [(f"service-{v}", rd, serve(v, rd, wr)) for v, (rd, wr) in services.items()]
        for name, reader, job in jobs:
            t = threading.Thread(target=self._run, args=(stop, participant, reader, job), daemon=True)
            t.name = f"ndod-ros2-{name}"
            t.start()

    def _run(self, stop: threading.Event, participant: Any, reader: Any, job: Callable[[], None]) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
        from cyclonedds.util import duration

        ws = WaitSet(participant)
        ws.attach(ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any))
        while not stop.is_set():
            try:
                ws.wait(duration(milliseconds=5))  # (the commands' thread also lands a silent stream)
                job()
            except Exception as exc:  # never the thread's end (a sample that cannot be decoded: counted)
                self.refuse("undecodable", f"{type(exc).__name__}: {exc}")

    def _serve(self, verb: str, rd: Any, wr: Any) -> None:
        for rq in rd.take(N=16):
            if isinstance(rq, msgs.TriggerRequest):
                wr.write(self.service(verb, rq))

    def _take(self, reader: Any, use: Callable[[Any], None], reason: str) -> None:
        for m in reader.take(N=64):
            if not hasattr(m, "header"):  # an invalid sample (a disposed instance): nothing to do
                continue
            try:
                use(m)
            except BadMessageError as exc:
                self.refuse(exc.reason, str(exc))
            except IpcError as exc:  # the handler's checks: limits, step, state, the trajectory's
                self.refuse("state" if exc.code == "bad_state" else reason, f"{exc.code}: {exc.message}")
            except Exception as exc:  # a message this code did not foresee
                self.refuse("error", f"{type(exc).__name__}: {exc}")
