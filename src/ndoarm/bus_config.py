"""The ``bus:`` section: which CAN interface and channel, its bit rate, the fast path and the DBC. Light to
import (ndoctl finds the daemon's socket by its channel); the bus itself is ndoarm/bus.py."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from ndoarm.config import Key


@dataclass(frozen=True, slots=True)
class BusConfig:
    interface: Annotated[str, Key("the python-can interface", lo=1, expect="a python-can interface name")] = (
        "virtual"
    )
    channel: Annotated[str, Key("the python-can channel", lo=1, expect="a channel name")] = "ndoarm"
    bitrate: Annotated[float, Key("the CAN bit rate", "bit/s", 10_000.0, 1_000_000.0)] = 1_000_000.0
    fast_path: Annotated[bool, Key("socketcan: the loop's frames straight on the socket (bus_fast.py)")] = (
        True
    )
    dbc: Annotated[
        str | None,
        Key(
            "the DBC file, relative to the config file (motor/dbcgen.py codec_for_config)",
            default_note="dbc/<config name>.dbc if shipped, else generated from the motor table",
        ),
    ] = None
