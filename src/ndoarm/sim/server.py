"""ndo-simarm: the simulated arm on a python-can bus (the imperative shell around sim.motor, sim.plant and
the protocol's motor side).

Pacing:
- ``lockstep``: simulated time advances by exactly one period each time every reachable joint has received
  a frame since the last advance. Each frame is answered at once with the state at its arrival, so the
  host's cycle k sees the state its cycle k-1 command started from (one sample old, like a real MIT-mode
  motor). Deterministic whatever the machine's load. When no frame has come for
  ``lockstep_idle_advance_s`` of wall time (the host died), time goes on one period per poll, so the
  motors' command timeout fires and the arm sags as a real one would.
- ``realtime``: simulated time follows the wall clock; the plant is integrated in periods as wall time
  passes, a few at a time so frames are never starved. On a machine too slow to keep up, the simulation
  runs slower than the wall clock (and counts ``lag_resets``) instead of freezing the bus.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np

from ndoarm.control.model import ArmParams, Vec3
from ndoarm.motor import Codec, JointMap, Rejected
from ndoarm.sim.config import SimConfig
from ndoarm.sim.inject import Injections
from ndoarm.sim.motor import MotorEmulator
from ndoarm.sim.plant import STIFF_RATE_HZ, SimPlant
from ndoarm.sim.replies import ReplyFaults

MAX_STEPS_PER_PUMP = 5  # realtime pacing: integrate at most this many periods between frame checks
MAX_LAG_S = 0.05  # realtime pacing: fall further behind the wall clock than this and the clock is re-anchored

TRUTH_COLUMNS = (
    "t",
    *(f"q{i}" for i in (1, 2, 3)),
    *(f"qd{i}" for i in (1, 2, 3)),
    *(f"tau{i}" for i in (1, 2, 3)),
    *(f"dist{i}" for i in (1, 2, 3)),
    *(f"enabled{i}" for i in (1, 2, 3)),
    *(f"timed_out{i}" for i in (1, 2, 3)),
)


class SimArm(ReplyFaults, Injections):
    def __init__(
        self,
        arm: ArmParams,
        joints: tuple[JointMap, JointMap, JointMap],
        codec: Codec,
        sim: SimConfig,
        bus: can.BusABC,
        *,
        clock: Callable[[], float] = time.monotonic,
        log: Any = None,
        truth_limit: int | None = None,
    ) -> None:
        self.joints = joints
        self.codec = codec
        self.cfg = sim
        self.bus = bus
        self.clock = clock
        self.log = log
        self.plant = SimPlant(arm, sim.q0, sim.disturbances, sim.plant_rate_hz, sim.hard_stops)
        self.motors = [MotorEmulator(j.motor, sim.command_timeout_s) for j in joints]
        self.rng = random.Random(sim.seed)
        self.pending: list[tuple[float, int, bytes]] = []
        self.commanded = [False, False, False]
        self.burst_left = [0, 0, 0]
        self._bursts_started: set[int] = set()
        self._malformed_done: set[int] = set()
        self.applied: Vec3 = (0.0, 0.0, 0.0)  # joint torques over the last integration step
        self.temperatures = [sim.temperature] * 3
        self.extra_cuts: list[tuple[float, float]] = []  # power cuts injected (sim/inject.py)
        self._off = False
        self._errors_done: set[int] = set()
        self.truth: deque[tuple[float, ...]] = deque(maxlen=truth_limit)  # ground truth, newest rows
        self.counters = {
            "frames": 0,
            "rejected": 0,
            "replies": 0,
            "dropped": 0,
            "delayed": 0,
            "malformed": 0,
            "silenced": 0,
            "advances": 0,
            "lag_resets": 0,
            "injected": 0,
        }
        self.power_up()
        self._t0 = clock()
        self._last_frame_wall = self._t0
        self._record()

    # -- time and state -------------------------------------------------------------------------------

    @property
    def lockstep(self) -> bool:
        return self.cfg.pace == "lockstep"

    def now(self) -> float:
        """Simulated time: what the motors' timeouts and the fault schedule run on."""
        return self.plant.t

    def wall(self) -> float:
        """Where simulated time should be in ``realtime`` pacing (the wall clock, re-anchored whenever
        the simulation fell more than MAX_LAG_S behind it)."""
        return self.clock() - self._t0

    def _motor_side(self, i: int, q: Vec3, qd: Vec3) -> tuple[float, float]:
        j = self.joints[i]
        return j.direction * (q[i] - j.zero_offset) * j.gear_ratio, j.direction * qd[i] * j.gear_ratio

    def _torques(self, t: float, q: Vec3, qd: Vec3) -> Vec3:
        out = [0.0, 0.0, 0.0]
        for i, m in enumerate(self.motors):
            self._apply_faults(i, t)
            p, v = self._motor_side(i, q, qd)
            j = self.joints[i]
            out[i] = j.direction * j.gear_ratio * m.torque(p, v, t)
        self.applied = (out[0], out[1], out[2])
        return self.applied

    def advance(self, duration: float) -> None:
        """Integrate the plant over ``duration``. A motor's kp / kd act between frames: then the motors'
        torque is re-evaluated at every step of STIFF_RATE_HZ. In torque mode (kp = kd = 0, what ndod
        sends) the torque does not depend on the state: it is evaluated once (the command timeout and the
        fault schedule are then resolved to one interval) and held over the plant's own steps."""
        plant = self.plant
        t_end = plant.t + duration
        if any(m.kp != 0.0 or m.kd != 0.0 for m in self.motors):
            n = max(1, math.ceil(duration * max(self.cfg.plant_rate_hz, STIFF_RATE_HZ) - 1e-9))
            h = duration / n
            for _ in range(n):
                tau = self._torques(plant.t, plant.q, plant.qd)
                plant.advance(tau, h, stiff=True)
        else:
            plant.advance(self._torques(plant.t, plant.q, plant.qd), duration)
        plant.t = t_end
        self.counters["advances"] += 1
        self._record()
        self._release(self.now())

    def _record(self) -> None:
        p = self.plant
        m = self.motors
        self.truth.append(
            (
                p.t,
                *p.link_q,  # the links' true state (a compliant joint's motor measures its rotor: 2.3d)
                *p.link_qd,
                *self.applied,
                *p.last_disturbance,
                *(float(x.enabled) for x in m),
                *(float(x.timed_out) for x in m),
            )
        )

    # -- frames ---------------------------------------------------------------------------------------

    def handle(self, msg: can.Message) -> None:
        if msg.is_extended_id and msg.arbitration_id == self.cfg.inject_id and not msg.is_error_frame:
            self.inject(bytes(msg.data))
            return
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            return
        cmd = self.codec.motor.decode_command(msg.arbitration_id, bytes(msg.data))
        if isinstance(cmd, Rejected):
            if cmd.reason != "unknown_id":  # other ids (our own replies, other nodes) are not for us
                self.counters["rejected"] += 1
            return
        self.counters["frames"] += 1
        self._last_frame_wall = self.clock()
        i = cmd.joint
        t = self.now()
        if self.silent(i, t):
            self.counters["silenced"] += 1
            if self.lockstep and self.powered_off(t):  # the unpowered arm still moves on in time
                self._commanded(i, t)
            return
        q, qd = self.plant.q, self.plant.qd
        p, _ = self._motor_side(i, q, qd)
        self.motors[i].on_frame(cmd, t, p)
        self._reply(i, t)
        if self.lockstep:
            self._commanded(i, t)

    def _commanded(self, i: int, t: float) -> None:
        """Lockstep: one period on once every reachable joint has had its frame."""
        self.commanded[i] = True
        off = self.powered_off(t)
        reachable = [k for k in range(3) if off or not self.silent(k, t)]
        if all(self.commanded[k] for k in reachable):
            self.commanded = [False, False, False]
            self.advance(self.cfg.period_s)

    # -- loops ----------------------------------------------------------------------------------------

    def pump(self, timeout: float = 0.0) -> int:
        """Handle every frame already received (waiting up to ``timeout`` for the first), and in realtime
        pacing integrate up to the wall clock. Returns the number of frames handled."""
        n = 0
        msg = self._recv(timeout)
        while msg is not None:
            self.handle(msg)
            n += 1
            msg = self._recv(0.0)
        if self.lockstep:
            idle = self.cfg.lockstep_idle_advance_s
            if idle is not None and self.clock() - self._last_frame_wall > idle:
                self.advance(self.cfg.period_s)  # the host went silent: time goes on without it
        else:
            target = self.wall()
            T = self.cfg.period_s
            steps = 0
            while self.plant.t + T <= target and steps < MAX_STEPS_PER_PUMP:  # frames wait at most this long
                self.advance(T)
                steps += 1
            if target - self.plant.t > MAX_LAG_S:  # cannot keep up (a slow or emulated machine): run slower
                self._t0 += target - self.plant.t
                self.counters["lag_resets"] += 1
            self._release(self.now())
        return n

    def _recv(self, timeout: float) -> can.Message | None:
        """A frame, or None; the link going down (ENETDOWN) is counted and waited out, as a motor would."""
        try:
            return self.bus.recv(timeout=timeout)
        except can.CanError:
            self.counters["recv_errors"] = self.counters.get("recv_errors", 0) + 1
            time.sleep(min(timeout, 0.01))
            return None

    def serve_forever(self, stop: threading.Event | None = None, duration: float | None = None) -> None:
        stop = stop or threading.Event()
        while not stop.is_set():
            self.pump(timeout=min(self.cfg.period_s, 0.01))
            if duration is not None and self.now() >= duration:
                break

    def write_truth(self, path: str | Path) -> Path:
        """Ground truth as CSV: time, true q, qd, the motors' joint torques, the external disturbance,
        enabled and timed-out flags per joint, one row per integrated period."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(
            p, np.array(self.truth), delimiter=",", header=",".join(TRUTH_COLUMNS), comments="", fmt="%.9g"
        )
        return p
