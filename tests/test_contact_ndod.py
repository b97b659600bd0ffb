"""Contact detection in the daemon (docs/controller.md 8j): a torque injected at a joint of the running
simulated arm (sim.inject_id, op 5, as the HIL suite does over vcan) while it tracks the paper
trajectory is reported with the joint and the residual and ends in the configured reaction."""

from __future__ import annotations

from dataclasses import replace

from ndoarm.control.gains import ContactConfig
from ndoarm.daemon.safety import State
from ndoarm.motor import EXIT_MOTOR_MODE
from ndoarm.sim.inject import OP_CONTACT

from .support import exited, inject_sim, tracking
from .support import inject as _inject

THRESHOLDS = (0.03, 0.1, 0.02)  # N m: as tested offline on the platform (tests/test_offline_feedback.py)


def _with_contact(reaction: str):
    def edit(cfg):
        c = ContactConfig(enabled=True, threshold=THRESHOLDS, cycles=3, reaction=reaction)
        return replace(cfg, controller=replace(cfg.controller, contact=c))

    return edit


def test_a_contact_while_tracking_faults_within_20_ms_naming_the_joint(rig):
    r = rig(inject_sim(), edit=_with_contact("fault"))
    d = r.daemon
    t0 = d.t
    res = tracking(r)
    r.wait_sim_time(t0 + res["approach_s"] + 3.0)  # mid-motion: qd_ref = cos 3 = -0.99 rad/s
    assert d.state == State.RUNNING and d.safety.counters.contacts == 0, d.fault_reason  # no false contact
    n0 = len(r.spy.frames)
    _inject(r, OP_CONTACT, 1, 0.25)  # ~20 % of the shoulder's peak torque on this trajectory
    r.wait(lambda d: d.state == State.FAULT, "the contact fault", timeout=60)
    assert d.fault_reason.startswith("contact: joint 1 (shoulder) external torque +"), d.fault_reason
    k_inject = round(r.sim.last_inject_t / d.T) - 1
    assert d.fault_k - k_inject <= 20, (d.fault_k, k_inject)
    print(f"contact: FAULT {d.fault_k - k_inject} cycles after the injection")
    frames = r.spy.wait_for(exited, "exit motor mode to every joint", n0)  # sent in the FAULT's cycle
    for cmd_id in (1, 2, 3):  # zero torque, then exit motor mode, on every joint
        mine = [m for m in frames if m.arbitration_id == cmd_id]
        exits = [i for i, m in enumerate(mine) if bytes(m.data) == EXIT_MOTOR_MODE]
        assert (
            exits and abs(d.codec.motor.decode_command(cmd_id, bytes(mine[exits[0] - 1].data)).t_ff) < 0.005
        )
    assert d.safety.counters.contacts == 1


def test_the_stop_reaction_holds_the_measured_pose_even_for_a_contact_at_a_reversal(rig):
    r = rig(inject_sim(), edit=_with_contact("stop"))
    d = r.daemon
    t0 = d.t
    res = tracking(r)
    r.wait_sim_time(t0 + res["approach_s"] + 1.6)  # at a reversal (qd_ref = cos 1.6 = -0.03 rad/s)
    assert d.state == State.RUNNING
    _inject(r, OP_CONTACT, 2, -0.06)
    r.wait(lambda d: d.state == State.HOLD, "the contact stop", timeout=60)
    assert d.safety.counters.contacts == 1 and d.state == State.HOLD
    held = d.motion.hold_q
    r.wait_sim_time(d.t + 0.3)
    assert d.state == State.HOLD
    # it holds where the contact found it (the elbow pushed, within a few mrad), not the plan's end
    assert abs(d.feedback.q[2] - held[2]) < 0.01, (d.feedback.q, held)
