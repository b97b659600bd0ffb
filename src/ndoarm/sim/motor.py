"""One MIT-mode motor as the host sees it on the bus (pure: no bus, no clock).

Behaviour modelled on the Katz / CubeMars / Damiao firmware (shared/research/anchors.md):
- commands are ignored until "enter motor mode" (FF*7 FC); "exit" (FD) means zero torque; "set zero"
  (FE) makes the current position the new zero;
- every received frame is answered with the motor's state (the caller sends the reply);
- torque = kp (p_des - p) + kd (v_des - v) + t_ff, saturated at the motor's peak torque;
- a command timeout (default 50 ms, like the Damiao / Katz timeout registers) zeroes the command and
  raises a flag (Damiao status 0xD "lost communication"); the next command clears it;
- an injected fault code (CubeMars error 1-6, Damiao status 8-14) switches the output off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ndoarm.motor import MotorCommand
from ndoarm.motor.table import MotorModel

DAMIAO_DISABLED, DAMIAO_ENABLED, DAMIAO_LOST_COMM = 0x0, 0x1, 0xD


@dataclass(slots=True)
class MotorEmulator:
    model: MotorModel
    timeout_s: float = 0.05
    enabled: bool = False
    p_des: float = 0.0
    v_des: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    t_ff: float = 0.0
    last_command_t: float = -math.inf
    timed_out: bool = False
    zero: float = 0.0  # motor-side position of the current zero
    fault_code: int = 0  # injected fault (0 = none)
    commands: int = 0
    ignored: int = 0

    def on_frame(self, cmd: MotorCommand, t: float, position_raw: float) -> None:
        """React to a decoded frame at time t (position_raw: output-shaft angle before zeroing)."""
        if cmd.kind == "enter":
            if self.model.reply != "damiao8":
                self.fault_code = 0  # CubeMars / Katz: a fresh entry into motor mode clears the error
            self.enabled = True
            self.last_command_t = t
            self.timed_out = False
        elif cmd.kind == "exit":
            self.enabled = False
            self._zero_command()
        elif cmd.kind == "zero":
            self.zero = position_raw
        elif cmd.kind == "clear":
            self.fault_code = 0  # Damiao: the clear-error frame
        elif self.enabled:
            self.p_des, self.v_des, self.kp, self.kd, self.t_ff = (
                cmd.p_des,
                cmd.v_des,
                cmd.kp,
                cmd.kd,
                cmd.t_ff,
            )
            self.last_command_t = t
            self.timed_out = False
            self.commands += 1
        else:
            self.ignored += 1

    def _zero_command(self) -> None:
        self.p_des = self.v_des = self.kp = self.kd = self.t_ff = 0.0

    def check_timeout(self, t: float) -> None:
        if (
            self.enabled
            and self.timeout_s > 0.0
            and not self.timed_out
            and t - self.last_command_t > self.timeout_s
        ):
            self.timed_out = True
            self._zero_command()

    def torque(self, position_raw: float, velocity: float, t: float) -> float:
        """Output torque (motor side, N m) at time t."""
        self.check_timeout(t)
        if not self.enabled or self.timed_out or self.fault_code:
            return 0.0
        tau = (
            self.kp * (self.p_des - (position_raw - self.zero))
            + self.kd * (self.v_des - velocity)
            + self.t_ff
        )
        lim = self.model.peak_torque
        return min(max(tau, -lim), lim)

    def code(self) -> int:
        """The reply's status/error field: CubeMars error code, Damiao status nibble, 0 for Katz."""
        if self.model.reply == "damiao8":
            if self.fault_code:
                return self.fault_code
            if self.timed_out:
                return DAMIAO_LOST_COMM
            return DAMIAO_ENABLED if self.enabled else DAMIAO_DISABLED
        return self.fault_code if self.model.reply == "cubemars8" else 0
