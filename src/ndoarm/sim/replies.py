"""The simulated motors' replies with the configured faults: error codes from a time on, silent joints,
dropped replies (random and in bursts), a malformed frame, a reply delay (a mixin of SimArm)."""

from __future__ import annotations

from typing import Any

import can


class ReplyFaults:
    """Needs the SimArm's cfg, joints, motors, plant, codec, rng, bus, counters and pending list."""

    cfg: Any
    pending: list[tuple[float, int, bytes]]

    def _apply_faults(self, i: int, t: float) -> None:
        """Each configured error once, from its time on (until the motor's fault is cleared)."""
        for n, e in enumerate(self.cfg.faults.errors):
            if e.joint == i and t >= e.time and n not in self._errors_done:
                self._errors_done.add(n)
                self.motors[i].fault_code = e.code

    def silent(self, i: int, t: float) -> bool:
        if self.powered_off(t):
            return True
        quiet = self.cfg.faults.silent
        return bool(quiet) and any(e.joint == i and t >= e.time for e in quiet)

    def powered_off(self, t: float) -> bool:
        """In a power cut: no motor receives or answers, and each comes back disabled (a cold start)."""
        if not self._off and not self.extra_cuts and not self.cfg.faults.power_cuts:
            return False  # no cut configured nor injected (the common case, on every frame)
        off = any(t0 <= t < t0 + dt for t0, dt in self.cfg.faults.power_cuts) or any(
            t0 <= t < t0 + dt for t0, dt in self.extra_cuts
        )
        if off:
            for m in self.motors:
                m.enabled = False
                m.timed_out = False
                m.p_des = m.v_des = m.kp = m.kd = m.t_ff = 0.0
        elif self._off:
            self.power_up()  # back from a power cut: a cold start, the encoders' zeros lost
        self._off = off
        return off

    def _reply(self, i: int, t: float) -> None:
        f = self.cfg.faults
        for k, e in enumerate(f.drop_bursts):
            if e.joint == i and t >= e.time and k not in self._bursts_started:
                self._bursts_started.add(k)
                self.burst_left[i] += e.count
        if self.burst_left[i] > 0:
            self.burst_left[i] -= 1
            self.counters["dropped"] += 1
            return
        if f.drop_probability[i] > 0.0 and self.rng.random() < f.drop_probability[i]:
            self.counters["dropped"] += 1
            return
        j = self.joints[i]
        for k, e in enumerate(f.malformed):
            if e.joint == i and t >= e.time and k not in self._malformed_done:
                self._malformed_done.add(k)
                self.counters["malformed"] += 1
                self._send(j.reply_id, b"\x00\x01\x02")
                return
        m = self.motors[i]
        p, v = self._motor_side(i, self.plant.q, self.plant.qd)
        tau_m = self.applied[i] / (j.direction * j.gear_ratio)
        arb, data = self.codec.motor.encode_reply(i, p - m.zero, v, tau_m, self.temperatures[i], m.code())
        if f.reply_delay_s > 0.0:
            self.counters["delayed"] += 1
            self.pending.append((t + f.reply_delay_s, arb, data))
        else:
            self._send(arb, data)

    def _release(self, t: float) -> None:
        if not self.pending:
            return
        due = [x for x in self.pending if x[0] <= t + 1e-12]
        self.pending = [x for x in self.pending if x[0] > t + 1e-12]
        for _, arb, data in due:
            self._send(arb, data)

    def _send(self, arb: int, data: bytes) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))
            self.counters["replies"] += 1
        except can.CanError as exc:  # a full TX queue drops the reply, as a real bus would
            if self.log:
                self.log.warning("reply_dropped", error=str(exc))
