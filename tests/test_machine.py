"""The state machine's table (daemon/machine.py), every (state, event) pair against a grid written out
here by hand: the next state where it is allowed, a refusal naming what the event needs and the state
it met where it is not. Then that the daemon changes state only through it."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from ndoarm.daemon.machine import Event, Machine, RefusedError, allows, reason, transition
from ndoarm.daemon.safety import State

# columns: IDLE HOLD RUNNING STOPPING FAULT HOMING STREAMING; "-" refused; else the next state's initial
COLS = (State.IDLE, State.HOLD, State.RUNNING, State.STOPPING, State.FAULT, State.HOMING, State.STREAMING)
LETTER = {"I": State.IDLE, "H": State.HOLD, "R": State.RUNNING, "S": State.STOPPING, "F": State.FAULT,
          "M": State.HOMING, "T": State.STREAMING}  # fmt: skip
GRID = """
enable               H - - - - - -
disable              - I I I - I I
start                - R - - - - -
stop                 - - S - - - S
estop                F F F F F F F
reset                - - - - I - -
home                 I - - - - - -
zero                 I - - - - - -
clear-faults         I - - - F - -
stream_begin         - T - - - - -
stream_end           - - - - - - S
setpoint             - - - - - - T
gains_change         I H - - F - -
shutdown             I I I I F I I
service_lost         I F F F F F F
seek                 M - - - - - -
homed                - - - - - H -
trajectory_finished  - - H - - - -
stopped              - - - H - - -
stream_holdover      - - - - - - S
contact              - H H H - - H
fault                F F F F F F F
loop_ended           I I I I F I I
"""
NAME = {
    "gains_change": Event.GAINS_SET,
    "trajectory_finished": Event.FINISHED,
    "stream_holdover": Event.HOLDOVER,
    "contact": Event.CONTACT,
}


def _grid() -> dict[Event, list[str]]:
    out = {}
    for line in GRID.strip().splitlines():
        name, *cells = line.split()
        ev = NAME.get(name) or Event[name.replace("-", "_").upper()]
        out[ev] = cells
    return out


def test_the_grid_covers_every_event() -> None:
    assert set(_grid()) == set(Event)


@pytest.mark.parametrize("event", list(Event), ids=lambda e: e.value)
@pytest.mark.parametrize("state", COLS, ids=lambda s: s.name)
def test_every_pair_is_allowed_or_refused_with_a_reason(state: State, event: Event) -> None:
    cell = _grid()[event][COLS.index(state)]
    if cell == "-":
        assert not allows(state, event)
        with pytest.raises(RefusedError) as ei:
            transition(state, event)
        msg = str(ei.value)
        assert msg == reason(state, event)
        assert msg.endswith(f"the daemon is {state.name}") or msg.endswith(
            f"the daemon is {state.name}: stop first"
        )
        # it names a state the event needs (one of the grid's allowed columns)
        needed = [COLS[i].name for i, c in enumerate(_grid()[event]) if c != "-"]
        assert any(n in msg.split(", the daemon is")[0] for n in needed), msg
    else:
        assert allows(state, event)
        assert transition(state, event) == LETTER[cell]


def test_the_operators_words_are_kept() -> None:
    assert reason(State.RUNNING, Event.ENABLE) == "enable needs IDLE, the daemon is RUNNING"
    assert reason(State.IDLE, Event.START) == "start needs HOLD, the daemon is IDLE"
    assert reason(State.HOLD, Event.RESET) == "reset clears a FAULT, the daemon is HOLD"
    assert reason(State.IDLE, Event.DISABLE).startswith("disable needs HOLD, RUNNING, STOPPING, HOMING or")


def test_the_machine_logs_each_change_and_refuses_without_changing() -> None:
    class Log:
        def __init__(self) -> None:
            self.lines: list[dict] = []

        def info(self, event: str, **kw) -> None:
            self.lines.append({"event": event, **kw})

    log = Log()
    m = Machine(log)
    m.fire(Event.ENABLE, k=3)
    assert m.state == State.HOLD and log.lines[-1]["new"] == "HOLD" and log.lines[-1]["k"] == 3
    with pytest.raises(RefusedError):
        m.fire(Event.RESET)
    assert m.state == State.HOLD and len(log.lines) == 1
    m.fire(Event.CONTACT)  # HOLD -> HOLD: allowed, no change, nothing logged
    assert len(log.lines) == 1


def test_state_is_assigned_in_one_module() -> None:
    """Nothing in the daemon but daemon/machine.py assigns a ``state`` (main.py's ``self.state`` is the
    systemd notifier's memory of the last state it reported)."""
    daemon = Path(__file__).resolve().parents[1] / "src" / "ndoarm" / "daemon"
    offenders = []
    for path in daemon.glob("*.py"):
        if path.name in ("machine.py", "main.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            for t in node.targets if isinstance(node, ast.Assign) else []:
                if isinstance(t, ast.Attribute) and t.attr == "state":
                    offenders.append(f"{path.name}:{node.lineno}")
    assert not offenders, offenders
