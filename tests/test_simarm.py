"""ndo-simarm tests, in process on python-can's `virtual` bus: the host side is written here."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import can
import numpy as np
import pytest

from ndoarm.config import ConfigError, load_yaml
from ndoarm.control.model import kinetic_energy, potential_energy
from ndoarm.control.params import parse_arm
from ndoarm.motor import JointReply, Rejected, parse_joints
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.sim.cli import main as simarm_main
from ndoarm.sim.config import (
    Disturbance,
    DropBurst,
    ErrorEvent,
    FaultConfig,
    JointEvent,
    SimConfig,
    parse_sim,
)
from ndoarm.sim.plant import SimPlant, disturbance_at
from ndoarm.sim.server import TRUTH_COLUMNS, SimArm

from .conftest import CONFIGS

PLATFORM = CONFIGS / "platform.yaml"
_chan = itertools.count()


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Rig:
    """A simulated arm and a host on one virtual channel."""

    def __init__(self, sim: SimConfig, clock=None, arm_overrides=None) -> None:
        d = load_yaml(PLATFORM)
        self.arm = parse_arm(d["arm"])
        if arm_overrides:
            self.arm = replace(self.arm, **arm_overrides)
        self.joints = parse_joints(d["joints"])
        chan = f"simtest{next(_chan)}"
        self.host_bus = can.Bus(interface="virtual", channel=chan, receive_own_messages=False)
        self.sim_bus = can.Bus(interface="virtual", channel=chan, receive_own_messages=False)
        self.host = codec_for_config(PLATFORM, self.joints)
        kw = {"clock": clock} if clock else {}
        self.sim = SimArm(
            self.arm, self.joints, codec_for_config(PLATFORM, self.joints), sim, self.sim_bus, **kw
        )

    def close(self) -> None:
        self.host_bus.shutdown()
        self.sim_bus.shutdown()

    def send(self, arb_data: tuple[int, bytes]) -> None:
        arb, data = arb_data
        self.host_bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

    def exchange(self, frames: list[tuple[int, bytes]]) -> list[JointReply | Rejected]:
        """Send frames, let the sim handle them, return what came back (decoded)."""
        for f in frames:
            self.send(f)
        self.sim.pump(0.0)
        out = []
        msg = self.host_bus.recv(timeout=0.0)
        while msg is not None:
            out.append(self.host.decode(msg.arbitration_id, bytes(msg.data)))
            msg = self.host_bus.recv(timeout=0.0)
        return out

    def enter_all(self) -> list:
        return self.exchange([self.host.special(i, "enter") for i in range(3)])

    def torques(self, tau) -> list:
        return self.exchange([self.host.encode_torque(i, tau[i]) for i in range(3)])


@pytest.fixture
def rig():
    made = []

    def make(sim: SimConfig | None = None, **kw) -> Rig:
        r = Rig(sim or SimConfig(), **kw)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


def test_closed_loop_tracks_a_sinusoid_in_lockstep(rig):
    """A PD + gravity-compensation controller written here tracks q_d = sin t through the simulated
    arm, its three motors and the CAN frames, on the platform config."""
    r = rig(SimConfig(pace="lockstep", q0=(0.0, 0.0, 0.0)))
    from ndoarm.control.model import consts, terms

    k = consts(r.arm.scaled(0.98))
    replies = r.enter_all()
    assert len(replies) == 3 and all(isinstance(x, JointReply) for x in replies)
    state = {x.joint: x for x in replies}
    kp, kd = (20.0, 20.0, 8.0), (0.6, 0.6, 0.15)
    errs = []
    T = 1e-3
    for n in range(6000):
        t = n * T
        q = [state[i].position for i in range(3)]
        qd = [state[i].velocity for i in range(3)]
        tt = terms(k, q[1], q[2])
        g = (0.0, tt.G2, tt.G3)
        tau = [g[i] + kp[i] * (math.sin(t) - q[i]) + kd[i] * (math.cos(t) - qd[i]) for i in range(3)]
        got = r.torques(tau)
        assert len(got) == 3 and all(isinstance(x, JointReply) for x in got), got
        state = {x.joint: x for x in got}
        errs.append([abs(math.sin(t) - q[i]) for i in range(3)])
    assert r.sim.plant.t == pytest.approx(6.0 + 1e-3, abs=1e-9)  # one set of enter frames + 6000 of commands
    e = np.array(errs)
    assert e[2000:].max() < 0.02, e[2000:].max(axis=0)
    truth = np.array(r.sim.truth)
    true_err = np.abs(truth[2000:, 1:4] - np.sin(truth[2000:, :1] - 1e-3))
    assert true_err.max() < 0.025


def test_commands_are_ignored_until_enter_and_exit_means_zero_torque(rig):
    r = rig()
    got = r.torques((1.0, 1.0, 1.0))  # not enabled: answered, ignored
    assert len(got) == 3 and r.sim.applied == (0.0, 0.0, 0.0)
    assert got[2].enabled is False  # the Damiao elbow reports it
    r.enter_all()
    r.torques((1.0, -2.0, 0.5))
    r.torques((1.0, -2.0, 0.5))
    assert r.sim.applied == pytest.approx((1.0, -2.0, 0.5), abs=0.01)
    assert r.exchange([r.host.encode_torque(2, 0.5)])[0].enabled is True
    r.exchange([r.host.special(i, "exit") for i in range(3)])
    r.exchange([r.host.encode_torque(i, 3.0) for i in range(3)])
    assert r.sim.applied == (0.0, 0.0, 0.0)


def test_torque_saturates_at_the_motor_limit(rig):
    r = rig()
    r.enter_all()
    r.torques((100.0, -100.0, 100.0))
    r.torques((100.0, -100.0, 100.0))
    assert r.sim.applied == (18.0, -18.0, 7.0)  # AK80-9 peak 18 N m, DM-J4310 peak 7 N m


def test_set_zero_re_zeroes_and_replies_are_quantized(rig):
    r = rig(SimConfig(q0=(0.3, -0.2, 0.1)))
    got = {x.joint: x for x in r.enter_all()}
    lsb = r.joints[0].motor.position.lsb
    for i, q in enumerate((0.3, -0.2, 0.1)):
        assert got[i].position == pytest.approx(q, abs=lsb / 2 + 1e-12)
        assert got[i].position != q  # quantized to the frame's resolution
        assert abs((got[i].position + 12.5) / lsb - round((got[i].position + 12.5) / lsb)) < 1e-6
    got = {x.joint: x for x in r.exchange([r.host.special(i, "zero") for i in range(3)])}
    got = {x.joint: x for x in r.exchange([r.host.special(i, "enter") for i in range(3)])}
    for i in range(3):
        assert abs(got[i].position) < 0.01  # the arm sagged a little under gravity in two periods


def test_command_timeout_zeroes_torque_and_raises_the_status(rig):
    clock = FakeClock()
    r = rig(SimConfig(pace="realtime", command_timeout_s=0.05), clock=clock)
    r.enter_all()
    for _ in range(20):  # 20 ms of commands at 1 kHz
        r.torques((0.3, 0.3, 0.3))
        clock.t += 1e-3
    last_cmd = clock.t - 1e-3
    assert r.sim.applied == pytest.approx((0.3, 0.3, 0.3), abs=0.01)
    for _ in range(80):  # commands stop; 80 ms pass
        clock.t += 1e-3
        r.sim.pump(0.0)
    truth = np.array(r.sim.truth)
    tau = truth[:, TRUTH_COLUMNS.index("tau3")]
    t = truth[:, 0]
    zero_from = t[np.nonzero(np.abs(tau) > 0)[0][-1] + 1]
    assert last_cmd < zero_from - 0.04 and zero_from <= last_cmd + 0.05 + 2e-3
    assert r.sim.applied == (0.0, 0.0, 0.0)
    assert all(m.timed_out for m in r.sim.motors)
    # on the bus: the Damiao elbow reports status 0xD (lost communication), so its fault is visible
    got = r.exchange([r.host.special(2, "zero")])
    assert got[0].fault == 0xD
    # a new command clears it
    r.torques((0.3, 0.3, 0.3))
    got = r.torques((0.3, 0.3, 0.3))
    assert got[2].fault == 0 and not r.sim.motors[2].timed_out


def test_fault_drop_probability(rig):
    r = rig(SimConfig(faults=FaultConfig(drop_probability=(0.0, 1.0, 0.0))))
    r.enter_all()
    for _ in range(50):
        got = r.torques((0.0, 0.0, 0.0))
        assert sorted(x.joint for x in got) == [0, 2]
    assert r.sim.counters["dropped"] == 51


def test_fault_drop_burst(rig):
    r = rig(SimConfig(faults=FaultConfig(drop_bursts=(DropBurst(0, 0.01, count=5),))))
    r.enter_all()
    missing = []
    for n in range(40):
        got = r.torques((0.0, 0.0, 0.0))
        if 0 not in [x.joint for x in got]:
            missing.append(n)
    assert len(missing) == 5 and missing == list(range(missing[0], missing[0] + 5))


def test_fault_reply_delay(rig):
    r = rig(SimConfig(faults=FaultConfig(reply_delay_s=0.003)))
    assert r.enter_all() == []  # nothing comes back at once
    got = []
    for _ in range(3):
        got.append(len(r.torques((0.0, 0.0, 0.0))))
    # sim time after the enter set: 1 ms; the replies sent at t come out once time reaches t + 3 ms
    assert got == [0, 3, 3] and r.sim.plant.t == pytest.approx(0.004)


def test_fault_silent_joint_and_lockstep_goes_on(rig):
    r = rig(SimConfig(faults=FaultConfig(silent=(JointEvent(1, 0.005),))))
    r.enter_all()
    for _ in range(20):
        got = r.torques((0.0, 0.0, 0.0))
    assert sorted(x.joint for x in got) == [0, 2]
    assert r.sim.plant.t == pytest.approx(0.021, abs=1e-9)
    assert r.sim.counters["silenced"] > 0


def test_fault_motor_error_code(rig):
    r = rig(
        SimConfig(faults=FaultConfig(errors=(ErrorEvent(0, 0.003, code=1), ErrorEvent(2, 0.003, code=0xB))))
    )
    r.enter_all()
    for _ in range(10):
        got = {x.joint: x for x in r.torques((0.5, 0.5, 0.5))}
    assert got[0].fault == 1  # CubeMars over-temperature
    assert got[2].fault == 0xB  # Damiao MOS over-temperature
    assert got[1].fault == 0
    assert r.sim.applied[0] == 0.0 and r.sim.applied[2] == 0.0 and r.sim.applied[1] != 0.0


def test_fault_malformed_frame(rig):
    r = rig(SimConfig(faults=FaultConfig(malformed=(JointEvent(2, 0.004),))))
    r.enter_all()
    seen = []
    for _ in range(10):
        seen += r.torques((0.0, 0.0, 0.0))
    bad = [x for x in seen if isinstance(x, Rejected)]
    assert len(bad) == 1 and bad[0].reason == "length" and bad[0].arbitration_id == 0x13


def test_plant_conserves_energy_unforced_frictionless():
    arm = replace(
        parse_arm(load_yaml(PLATFORM)["arm"]), viscous=(0, 0, 0), coulomb=(0, 0, 0), payload_mass=0.2
    )
    p = SimPlant(arm, (0.3, 0.4, -0.5), (), 10_000.0)
    p.x = (0.3, 0.4, -0.5, 0.8, -0.6, 1.0)

    def energy():
        return kinetic_energy(arm, p.q, p.qd) + potential_energy(arm, p.q)

    e0 = energy()
    scale = abs(e0) + kinetic_energy(arm, p.q, p.qd)
    worst = 0.0
    for _ in range(100):
        p.advance((0.0, 0.0, 0.0), 0.1)
        worst = max(worst, abs(energy() - e0))
    assert p.t == pytest.approx(10.0)
    assert worst / scale < 1e-6


def test_disturbances_step_sine_impulse():
    ds = (
        Disturbance("step", 0, torque=0.5, time=1.0),
        Disturbance("sine", 1, torque=0.2, time=0.0, frequency_hz=1.0),
        Disturbance("impulse", 2, torque=2.0, time=2.0, duration=0.01),
    )
    assert disturbance_at(ds, 0.99)[0] == 0.0 and disturbance_at(ds, 1.0)[0] == 0.5
    assert disturbance_at(ds, 0.25)[1] == pytest.approx(0.2)
    assert disturbance_at(ds, 2.005)[2] == 2.0 and disturbance_at(ds, 2.011)[2] == 0.0


def test_disturbance_shows_in_the_ground_truth(rig, tmp_path):
    r = rig(SimConfig(disturbances=(Disturbance("step", 1, torque=0.4, time=0.01),)))
    r.enter_all()
    for _ in range(30):
        r.torques((0.0, 0.0, 0.0))
    path = r.sim.write_truth(tmp_path / "truth.csv")
    data = np.genfromtxt(path, delimiter=",", names=True)
    assert list(data.dtype.names) == list(TRUTH_COLUMNS)
    assert data["dist2"][0] == 0.0 and data["dist2"][-1] == pytest.approx(0.4)
    assert len(data) == 31 + 1


def test_sim_config_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"sim\.pace: expected one of realtime, lockstep"):
        parse_sim({"pace": "fast"})
    with pytest.raises(ConfigError, match=r"sim\.disturbances\[0\]\.joint: expected a joint index"):
        parse_sim({"disturbances": [{"kind": "step", "joint": 3, "torque": 1}]})
    with pytest.raises(ConfigError, match=r"sim\.faults\.errors\[0\]\.code: expected an error code"):
        parse_sim({"faults": {"errors": [{"joint": 0, "time": 1, "code": 99}]}})
    with pytest.raises(ConfigError, match=r"sim\.plant_rate_hz: expected a number >= 1000"):
        parse_sim({"plant_rate_hz": 500})


def test_cli_runs_and_writes_ground_truth(tmp_path):
    truth = tmp_path / "gt.csv"
    rc = simarm_main(
        ["--config", str(PLATFORM), "--interface", "virtual", "--channel", "clitest", "--pace", "realtime",
         "--duration", "0.05", "--ground-truth", str(truth)]
    )  # fmt: skip
    assert rc == 0 and truth.read_text().startswith("t,q1,q2,q3")
    bad = tmp_path / "bad.yaml"
    bad.write_text("arm: {}\n")
    assert simarm_main(["--config", str(bad)]) == 2


def test_lockstep_goes_on_alone_when_the_host_is_silent(rig):
    """A dead host must not freeze a lockstep arm: after lockstep_idle_advance_s of silence (wall clock)
    time goes on, so the motors' command timeout fires."""
    clock = FakeClock()
    r = rig(SimConfig(pace="lockstep", lockstep_idle_advance_s=0.5), clock=clock)
    r.enter_all()
    r.torques((0.3, 0.3, 0.3))
    t_stop = r.sim.plant.t
    for _ in range(10):  # 0.4 s of silence: still frozen
        clock.t += 0.04
        r.sim.pump(0.0)
    assert r.sim.plant.t == t_stop
    for _ in range(100):  # then it advances one period per poll
        clock.t += 0.01
        r.sim.pump(0.0)
    assert r.sim.plant.t > t_stop + 0.05
    assert all(m.timed_out for m in r.sim.motors) and r.sim.applied == (0.0, 0.0, 0.0)
