"""ndod's state machine as one table (pure): (state, event) -> next state, or a refusal with its reason.
Every state change in the daemon goes through ``transition``; every "X needs state Y" guard is this
table's, once (the loop's handlers, the service process and the in-process API all ask it).

States (daemon/safety.py ``State``): IDLE (motors disabled, replies read), HOLD (enabled, holding a
pose), RUNNING (a plan: approach + trajectory), STOPPING (the smooth stop to rest), HOMING (guided
moves to the mechanical stops), STREAMING (a client's setpoints), FAULT (zero torque, motor mode exited,
latched until reset).

Events are requests (an operator's or a client's) or what the cycle observed (a plan finished, a stop
ended, a stream went silent, a homing run completed, a contact, a failed check). An event allowed in a
state but that leaves it as it is (zero, clear_faults, gains_set, setpoint) is in the table too, so that
the guard is the table's.
"""

from __future__ import annotations

from enum import Enum

from ndoarm.daemon.safety import ACTIVE, State

IDLE, HOLD, RUNNING, STOPPING, FAULT, HOMING, STREAMING = (
    State.IDLE,
    State.HOLD,
    State.RUNNING,
    State.STOPPING,
    State.FAULT,
    State.HOMING,
    State.STREAMING,
)


class Event(Enum):
    # requests
    ENABLE = "enable"
    DISABLE = "disable"
    START = "start"
    STOP = "stop"
    ESTOP = "estop"
    RESET = "reset"
    HOME = "home"  # absolute and band joints at once (stays IDLE)
    ZERO = "zero"
    CLEAR_FAULTS = "clear-faults"
    STREAM_BEGIN = "stream_begin"
    STREAM_END = "stream_end"
    SETPOINT = "setpoint"
    GAINS_SET = "gains change"
    SHUTDOWN = "shutdown"
    SERVICE_LOST = "service_lost"
    # what the cycle observed
    SEEK = "seek"  # home: a stop joint's guided move begins
    HOMED = "homed"  # the last guided move backed off
    FINISHED = "trajectory finished"
    STOPPED = "stopped"
    HOLDOVER = "stream holdover"
    CONTACT = "contact (reaction: stop)"
    FAULT = "fault"  # a failed check
    LOOP_ENDED = "loop ended"


E = Event
_ALL = tuple(State)
_SAFE = (IDLE, HOLD, FAULT)  # where the controller's gains may change (the arm at rest or disabled)

# (event) -> {state: next state}; a state missing from an event's row refuses it
TABLE: dict[Event, dict[State, State]] = {
    E.ENABLE: {IDLE: HOLD},
    E.DISABLE: {s: IDLE for s in ACTIVE},
    E.START: {HOLD: RUNNING},
    E.STOP: {RUNNING: STOPPING, STREAMING: STOPPING},  # STREAMING: as stream_end
    E.ESTOP: {s: FAULT for s in _ALL},
    E.RESET: {FAULT: IDLE},
    E.HOME: {IDLE: IDLE},
    E.ZERO: {IDLE: IDLE},
    E.CLEAR_FAULTS: {IDLE: IDLE, FAULT: FAULT},
    E.STREAM_BEGIN: {HOLD: STREAMING},
    E.STREAM_END: {STREAMING: STOPPING},
    E.SETPOINT: {STREAMING: STREAMING},
    E.GAINS_SET: {s: s for s in _SAFE},
    E.SHUTDOWN: {**{s: IDLE for s in ACTIVE}, IDLE: IDLE, FAULT: FAULT},
    E.SERVICE_LOST: {**{s: FAULT for s in ACTIVE}, IDLE: IDLE, FAULT: FAULT},
    E.SEEK: {IDLE: HOMING},
    E.HOMED: {HOMING: HOLD},
    E.FINISHED: {RUNNING: HOLD},
    E.STOPPED: {STOPPING: HOLD},
    E.HOLDOVER: {STREAMING: STOPPING},
    E.CONTACT: {RUNNING: HOLD, STOPPING: HOLD, STREAMING: HOLD, HOLD: HOLD},
    E.FAULT: {s: FAULT for s in _ALL},
    E.LOOP_ENDED: {**{s: IDLE for s in ACTIVE}, IDLE: IDLE, FAULT: FAULT},
}

# how a refusal reads: "<what> needs <states>, the daemon is <state>" (the words operators know)
NEEDS: dict[Event, str] = {
    E.RESET: "reset clears a FAULT",
    E.ZERO: "zero needs IDLE (the arm held by hand)",
    E.SETPOINT: "setpoints need STREAMING (stream_begin)",
    E.GAINS_SET: "gains change in IDLE, HOLD or FAULT",
}


class RefusedError(Exception):
    """An event the table does not allow in the current state; the message says what it needs."""


def _names(states: list[State]) -> str:
    names = [s.name for s in states]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " or " + names[-1]


def reason(state: State, event: Event) -> str:
    """Why ``event`` is refused in ``state``."""
    row = TABLE[event]
    what = NEEDS.get(event) or f"{event.value} needs {_names([s for s in State if s in row])}"
    tail = ": stop first" if event == E.GAINS_SET else ""
    return f"{what}, the daemon is {state.name}{tail}"


def allows(state: State, event: Event) -> bool:
    return state in TABLE[event]


def transition(state: State, event: Event) -> State:
    """The next state, or RefusedError naming what the event needs."""
    nxt = TABLE[event].get(state)
    if nxt is None:
        raise RefusedError(reason(state, event))
    return nxt


def allowed_by_name(state_name: str, event: Event) -> str | None:
    """For the service process, which knows the loop's state by name: None, or the refusal's reason."""
    s = State[state_name]
    return None if allows(s, event) else reason(s, event)


class Machine:
    """The daemon's state, changed only by ``fire`` (every change logged with its reason)."""

    def __init__(self, log: object) -> None:
        self.state = State.IDLE
        self.log = log
        self.changes = 0

    def check(self, event: Event) -> None:
        """RefusedError if the event is not allowed now (before a request does anything)."""
        if not allows(self.state, event):
            raise RefusedError(reason(self.state, event))

    def fire(self, event: Event, why: str = "", k: int = -1) -> State:
        old = self.state
        new = transition(old, event)
        if new != old:
            self.log.info("state", old=old.name, new=new.name, on=event.value, why=why or event.value, k=k)  # type: ignore[attr-defined]
            self.state = new
            self.changes += 1
        return new
