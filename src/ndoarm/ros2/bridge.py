"""ndod on a ROS 2 system, over DDS (Cyclone DDS's Python binding; no rclpy): runs in ndod's service
process, never on the loop's interpreter. It reads the telemetry ring the loop writes (the loop never
waits for it) and reaches the loop only through the service's request handler, as a socket client does.

Out: sensor_msgs/JointState on ``joint_states`` (the replies' angles and velocities, the commanded
torque as effort), decimated to ``rate_hz``, stamped at the instant the angles were measured (t - T on
the loop's clock, put on the system clock at each batch read: the newest row is now; stamps never go
back); diagnostic_msgs/DiagnosticArray on ``diagnostics`` (state, fault, homing).

In, with ``ros2.commands`` only (ros2/inputs.py): /joint_commands, a JointTrajectory, the Trigger
services. QoS: ROS 2's default (reliable, volatile, keep last 10), or as configured (``reliability``,
``depth``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from ndoarm.ros2 import msgs
from ndoarm.ros2.config import LOOP_RATE_HZ, Ros2Config, cyclone_xml
from ndoarm.ros2.inputs import VERBS, Inputs
from ndoarm.telemetry import COLUMNS, Ring

_I = {c: i for i, c in enumerate(COLUMNS)}
Q, QD, TAU = ([_I[f"{p}{j}"] for j in (1, 2, 3)] for p in ("q", "qd", "tau"))


class Ros2Bridge:
    def __init__(
        self,
        cfg: Ros2Config,
        handler: Callable[..., Any],
        ring: Ring,
        joints: tuple[str, ...],
        log: Any,
        precheck: Callable[[dict[str, Any], list[float]], None] | None = None,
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
            "refused": {},  # by reason (docs/ros2.md)
        }
        self.inputs = Inputs(cfg, handler, joints, self.counters, log, precheck) if cfg.commands else None
        self.last_stamp = 0.0  # the newest JointState's stamp (stamps never go back)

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
        if self.inputs is not None:  # (none is read unless ros2.commands)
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
        ):
            threading.Thread(target=target, args=(stop,), name=name, daemon=True).start()
        if self.inputs is not None:
            self.inputs.start(stop, self.participant, self.r_cmd, self.r_traj, self.services)

    # -- out ------------------------------------------------------------------------------------------

    def joint_state(self, row: Any, epoch: float) -> msgs.JointState:
        """One ring row -> JointState, stamped at the angles' instant (t - T), ``epoch`` the system clock
        less the loop's for this batch (the newest row read is now); stamps never go back."""
        at = max(self.last_stamp, epoch + float(row[1]) - self.period)
        self.last_stamp = at
        header = msgs.Header(msgs.stamp(max(0.0, at)), self.cfg.frame_id)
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
            if not len(rows):
                continue
            epoch = time.time() - float(rows[-1][1])  # the newest row is now, on the system clock
            for row in rows:
                if int(row[0]) % self.step:
                    continue
                try:
                    self.w_state.write(self.joint_state(row, epoch))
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
