"""ndod on a ROS 2 system, over DDS (Cyclone DDS's Python binding; no rclpy): runs in ndod's service
process, never on the loop's interpreter. It reads the telemetry ring the loop writes (the loop never
waits for it) and reaches the loop only through the service's request handler, as a socket client does:
every command is checked there, as a client's is.

Out: sensor_msgs/JointState on ``joint_states`` (the replies' angles and velocities, the commanded
torque as effort; stamped with the instant the angles were measured, t - T on the loop's clock, mapped
once onto the system clock), decimated to ``rate_hz``; diagnostic_msgs/DiagnosticArray on
``diagnostics`` (state, fault, homing).

In: sensor_msgs/JointState on ``joint_commands`` (positions, optional velocities) as streamed setpoints:
the first, in HOLD, begins a stream; when they stop, the stream's holdover brings the arm to rest.
trajectory_msgs/JointTrajectory on ``joint_trajectory``: loaded (as a file is, validated) and started.
std_srvs/Trigger services ``<services>/enable``, ``disable``, ``stop``, ``estop``, ``reset``. A bad
message (wrong or missing joint names, NaN, out of limits, the wrong state) is refused, counted by its
reason, logged, and moves nothing. QoS: ROS 2's default (reliable, volatile, keep last 10), or as
configured (``reliability``, ``depth``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from ndoarm.ipc import IpcError
from ndoarm.ros2 import msgs
from ndoarm.ros2.config import LOOP_RATE_HZ, Ros2Config, cyclone_xml
from ndoarm.telemetry import COLUMNS, Ring

VERBS = ("enable", "disable", "stop", "estop", "reset")
TRAJECTORY_NAME = "ros2"  # the name a JointTrajectory is loaded under (replacing the previous one)
_I = {c: i for i, c in enumerate(COLUMNS)}
Q, QD, TAU = ([_I[f"{p}{j}"] for j in (1, 2, 3)] for p in ("q", "qd", "tau"))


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
        raise BadMessageError("names", f"{what}: joint names {names} are not the arm's {list(joints)}")
    if len(values) != len(names):
        raise BadMessageError("shape", f"{what}: {len(values)} values for {len(names)} joints")
    at = {n: float(v) for n, v in zip(names, values, strict=True)}
    return [at[n] for n in joints]


class Ros2Bridge:
    def __init__(
        self, cfg: Ros2Config, handler: Callable[..., Any], ring: Ring, joints: tuple[str, ...], log: Any
    ) -> None:
        self.cfg, self.handler, self.ring, self.joints, self.log = cfg, handler, ring, joints, log
        self.period = 1.0 / LOOP_RATE_HZ
        self.step = max(1, round(LOOP_RATE_HZ / cfg.rate_hz))
        self.counters: dict[str, Any] = {
            "joint_states_sent": 0,
            "joint_states_dropped": 0,  # a write that failed
            "ring_lost": 0,  # rows the ring overwrote before they were read
            "diagnostics_sent": 0,
            "commands_accepted": 0,
            "trajectories_started": 0,
            "services_answered": 0,
            "refused": {},  # by reason: names, shape, setpoint, state, trajectory, <service>
        }
        self.source = _Source()
        self.stream_mine = False  # this bridge began the stream its setpoints go to
        self.epoch: float | None = None  # system clock - loop clock, fixed at the first row read

    # -- DDS ------------------------------------------------------------------------------------------

    def open(self) -> None:
        from cyclonedds.core import Policy, Qos
        from cyclonedds.domain import Domain, DomainParticipant
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        from cyclonedds.util import duration

        c = self.cfg
        self.domain = Domain(c.domain_id, cyclone_xml(c))
        dp = self.participant = DomainParticipant(c.domain_id)
        rel = (
            Policy.Reliability.Reliable(duration(milliseconds=100))
            if c.reliability == "reliable"
            else Policy.Reliability.BestEffort
        )
        qos = Qos(  # ROS 2's default profile unless configured, plain CDR as rmw_cyclonedds writes it
            rel,
            Policy.Durability.Volatile,
            Policy.History.KeepLast(c.depth),
            Policy.DataRepresentation(use_cdrv0_representation=True),
        )

        def writer(name: str, typ: type) -> Any:
            return DataWriter(dp, Topic(dp, name, typ, qos=qos), qos=qos)

        def reader(name: str, typ: type) -> Any:
            return DataReader(dp, Topic(dp, name, typ, qos=qos), qos=qos)

        self.w_state = writer(msgs.dds_topic(c.joint_states), msgs.JointState)
        self.w_diag = writer(msgs.dds_topic(c.diagnostics), msgs.DiagnosticArray)
        self.r_cmd = reader(msgs.dds_topic(c.joint_commands), msgs.JointState)
        self.r_traj = reader(msgs.dds_topic(c.joint_trajectory), msgs.JointTrajectory)
        self.services = {}
        for verb in VERBS:
            rq, rr = msgs.dds_service(f"{c.services}/{verb}")
            self.services[verb] = (reader(rq, msgs.TriggerRequest), writer(rr, msgs.TriggerResponse))

    def start(self, stop: threading.Event) -> None:
        self.open()
        for target, name in (
            (self._states, "ndod-ros2-states"),
            (self._diagnostics, "ndod-ros2-diagnostics"),
            (self._inputs, "ndod-ros2-inputs"),
        ):
            threading.Thread(target=target, args=(stop,), name=name, daemon=True).start()

    # -- out ------------------------------------------------------------------------------------------

    def joint_state(self, row: Any) -> msgs.JointState:
        """One ring row -> JointState, stamped at the angles' instant (t - T) on the system clock."""
        t = float(row[1]) - self.period
        if self.epoch is None:
            self.epoch = time.time() - t
        header = msgs.Header(msgs.stamp(max(0.0, self.epoch + t)), self.cfg.frame_id)
        return msgs.JointState(
            header,
            list(self.joints),
            [float(row[i]) for i in Q],
            [float(row[i]) for i in QD],
            [float(row[i]) for i in TAU],
        )

    def _states(self, stop: threading.Event) -> None:
        nxt = self.ring.count
        wait = max(0.002, 1.0 / self.cfg.rate_hz)
        while not stop.wait(wait):
            rows, nxt, lost = self.ring.read(nxt)
            self.counters["ring_lost"] += int(lost)
            for row in rows:
                if int(row[0]) % self.step:
                    continue
                try:
                    self.w_state.write(self.joint_state(row))
                    self.counters["joint_states_sent"] += 1
                except Exception:  # a DDS write error: counted, the next row goes on
                    self.counters["joint_states_dropped"] += 1

    def diagnostic(self, st: dict[str, Any]) -> msgs.DiagnosticArray:
        state, fault = st["state"], st.get("fault") or ""
        homed = st["homing"]["all_homed"]
        level = msgs.ERROR if state == "FAULT" else msgs.WARN if not homed else msgs.OK
        message = f"{state}: {fault}" if fault and state == "FAULT" else state
        values = [
            msgs.KeyValue("state", state),
            msgs.KeyValue("fault", fault),
            msgs.KeyValue("all_homed", str(homed).lower()),
            msgs.KeyValue("controller", str(st.get("controller", ""))),
            msgs.KeyValue("bus_state", str(st["bus"]["state"])),
            *(
                msgs.KeyValue(f"{j['name']}.homed", str(j.get("homing_homed", "")).lower())
                for j in st["joints"]
            ),
        ]
        status = msgs.DiagnosticStatus(level, "ndod", message, str(st["bus"]["channel"]), values)
        return msgs.DiagnosticArray(msgs.Header(msgs.stamp(time.time()), self.cfg.frame_id), [status])

    def _diagnostics(self, stop: threading.Event) -> None:
        while not stop.wait(1.0 / self.cfg.diagnostics_hz):
            try:
                self.w_diag.write(self.diagnostic(self.handler("status", {})))
                self.counters["diagnostics_sent"] += 1
            except Exception as exc:  # the loop gone (the service exits then), a DDS error: logged
                self.log.warning("ros2_diagnostics_failed", error=str(exc))

    # -- in -------------------------------------------------------------------------------------------

    def refuse(self, reason: str, why: str) -> None:
        r = self.counters["refused"]
        r[reason] = r.get(reason, 0) + 1
        self.log.warning("ros2_refused", reason=reason, why=why)

    def command(self, m: msgs.JointState) -> None:
        """A /joint_commands message -> a setpoint (a stream begun in HOLD); BadMessageError, IpcError."""
        q = in_order(list(m.name), list(m.position), self.joints, "joint_commands position")
        qd = (
            in_order(list(m.name), list(m.velocity), self.joints, "joint_commands velocity")
            if m.velocity
            else None
        )
        state = self.handler("status", {})["state"]  # (a snapshot: at most 20 ms old)
        begun = False
        if state == "HOLD":
            try:
                self.handler("stream_begin", {})
                begun = True
            except IpcError as exc:  # the stream begun already (the snapshot older than it)? else:
                if exc.code != "bad_state":
                    raise
        elif state != "STREAMING":
            raise BadMessageError("state", f"joint_commands: ndod is {state}; streaming starts from HOLD")
        sp: dict[str, Any] = {"q": q} if qd is None else {"q": q, "qd": qd}
        try:
            self.handler("setpoint", sp, self.source)  # checked there: limits, step, state
        except IpcError:
            if begun:  # begun for this message alone: ended at once, the reference never moved
                self.handler("stream_end", {})
            raise
        self.counters["commands_accepted"] += 1

    def trajectory(self, m: msgs.JointTrajectory) -> None:
        """A JointTrajectory -> loaded as ``ros2`` (validated as a file is) and started."""
        names = list(m.joint_names)
        if not m.points:
            raise BadMessageError("trajectory", "joint_trajectory: no points")
        t = [msgs.seconds(p.time_from_start) for p in m.points]
        q = [
            in_order(names, list(p.positions), self.joints, f"point {i} positions")
            for i, p in enumerate(m.points)
        ]
        req: dict[str, Any] = {"name": TRAJECTORY_NAME, "t": t, "q": q, "replace": True}
        if all(p.velocities for p in m.points):
            req["qd"] = [in_order(names, list(p.velocities), self.joints, "velocities") for p in m.points]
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

    def _inputs(self, stop: threading.Event) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
        from cyclonedds.util import duration

        ws = WaitSet(self.participant)
        mask = SampleState.Any | ViewState.Any | InstanceState.Any
        for r in (self.r_cmd, self.r_traj, *(rd for rd, _ in self.services.values())):
            ws.attach(ReadCondition(r, mask))
        while not stop.is_set():
            ws.wait(duration(milliseconds=100))
            self._take(self.r_cmd, self.command, "setpoint")
            self._take(self.r_traj, self.trajectory, "trajectory")
            for verb, (rd, wr) in self.services.items():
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
            except Exception as exc:  # never the thread's end: a message this code did not foresee
                self.refuse("error", f"{type(exc).__name__}: {exc}")
