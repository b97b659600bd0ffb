"""Where a config puts the control socket: its ``ipc:`` section (the schema's), the socket path and group
ndod listens with, and the socket a client finds from the config (``bus.channel``). Reads the config's
YAML only (ndoctl's start-up stays light: no section but ``ipc`` and the channel is checked here)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from ndoarm.bus_config import BusConfig
from ndoarm.config import Key, load, load_yaml, resolve_config
from ndoarm.ipc import socket_path_for


@dataclass(frozen=True, slots=True)
class IpcConfig:
    """The ``ipc:`` section."""

    socket: Annotated[
        str | None,
        Key(
            "the control socket's path (default: CHANNEL.sock in /run/ndod or $XDG_RUNTIME_DIR/ndod)",
            expect="a path",
        ),
    ] = None
    group: Annotated[
        str | None, Key("the group whose members may use the socket (mode 0660)", expect="a group name")
    ] = None


def _settings(data: dict, channel: str, client: bool) -> tuple[Path, str | None]:
    ipc = load(IpcConfig, data.get("ipc"), "ipc")
    return (Path(ipc.socket) if ipc.socket else socket_path_for(channel, client)), ipc.group


def ipc_settings(config_path: Path, channel: str, client: bool = False) -> tuple[Path, str | None]:
    """(socket path, group) from the config's ``ipc:`` section, else ``socket_path_for``."""
    return _settings(load_yaml(config_path), channel, client)


def config_socket(name_or_path: str, channel: str | None = None) -> Path:
    """The socket a client finds from the daemon's config (its ``bus.channel``, or the one given)."""
    data = load_yaml(resolve_config(name_or_path))
    if channel is None:
        channel = load(BusConfig, data.get("bus"), "bus").channel
    return _settings(data, channel, client=True)[0]
