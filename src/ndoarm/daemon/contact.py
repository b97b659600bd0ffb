"""The daemon's reaction to a contact the controller's detector reports (docs/controller.md 8j,
docs/safety.md "Contact"): ``fault`` (zero torque, then exit motor mode) or ``stop`` (hold the measured
pose), logged with the joint, the residual and the threshold. Also the log of the Coulomb adaptations
the controller makes at reversals (8k): rare (a joint's reversal at most), each one line."""

from __future__ import annotations

from typing import Any

from ndoarm.control.contact import Contact
from ndoarm.daemon.machine import Event
from ndoarm.daemon.safety import State

# Where a contact is a contact: while the arm follows a reference or holds one. Not while homing (a
# guided move into a mechanical stop is a contact by design) and not while disabled.
CONTACT_STATES = (State.RUNNING, State.STOPPING, State.STREAMING, State.HOLD)


def on_contact(d: Any) -> str | None:
    """After the controller's step: log its Coulomb adaptations (8k); if it reported a contact in a state
    where that means one, log it and react; return the FAULT reason for ``fault``, else None."""
    if d.controller.last_adaptations:
        log_adaptations(d)
    c: Contact | None = d.controller.last_contact
    if c is None or d.state not in CONTACT_STATES:
        return None
    name = d.cfg.joints[c.joint].name
    reaction = d.controller.cfg.contact.reaction
    d.log.warning(
        "contact",
        joint=c.joint,
        joint_name=name,
        residual_nm=round(c.residual, 4),
        threshold_nm=round(c.threshold, 4),
        reaction=reaction,
        state=d.state.name,
        k=d.k,
    )
    d.safety.counters.contacts += 1
    if reaction == "fault":
        return (
            f"contact: joint {c.joint} ({name}) external torque {c.residual:+.3g} N m "
            f"beyond {c.threshold:.3g} N m"
        )
    d.motion.hold(d.feedback.position())
    d.go(Event.CONTACT, f"contact on joint {c.joint} ({name}): holding the measured pose")
    d.controller.contact.reset()
    return None


def log_adaptations(d: Any) -> None:
    for a in d.controller.last_adaptations:
        d.log.info(
            "friction_adapted",
            joint=a.joint,
            joint_name=d.cfg.joints[a.joint].name,
            coulomb_nm=round(a.new, 4),
            was_nm=round(a.old, 4),
            jump_nm=round(a.jump, 4),
            k=d.k,
        )
