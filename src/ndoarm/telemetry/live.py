"""A live telemetry stream for the tools engineers already use: PlotJuggler's "UDP Server" data source
(JSON parser, "timestamp" field). Runs in ndod's service process, reading the shared ring the loop
writes: the loop never waits for it. Opt-in (``telemetry.live.plotjuggler``), sent to loopback unless
``allow_remote``; non-blocking sends, bounded by ``rate_hz`` (rows decimated), drops and ring overruns
counted (``stats`` ``telemetry_live``)."""

from __future__ import annotations

import ipaddress
import json
import socket
import threading
from dataclasses import dataclass
from typing import Annotated, Any

from ndoarm.config import FieldError, Key, load
from ndoarm.telemetry.ring import COLUMNS, Ring

LOOP_RATE_HZ = 1000.0


@dataclass(frozen=True, slots=True)
class PlotJugglerConfig:
    """``telemetry.live.plotjuggler``: where PlotJuggler's UDP server listens, and how often rows go."""

    host: Annotated[
        str,
        Key("the receiver's IP address (not a name); loopback unless allow_remote", expect="an IP address"),
    ] = "127.0.0.1"
    port: Annotated[
        int,
        Key(
            "the receiver's UDP port (9870: PlotJuggler's default)",
            lo=1,
            hi=65535,
            expect="a UDP port 1..65535",
        ),
    ] = 9870
    rate_hz: Annotated[
        float,
        Key(
            "rows sent per second (CHOSEN: smooth plots at ~60 kB/s), decimated from the loop's",
            "Hz",
            1.0,
            LOOP_RATE_HZ,
            source="CHOSEN",
        ),
    ] = 100.0
    allow_remote: Annotated[bool, Key("send telemetry off this host (a host that is not loopback)")] = False

    def __post_init__(self) -> None:
        check_host(self.host, self.allow_remote, "to send telemetry off this host")


def check_host(host: str, allow_remote: bool, what: str) -> None:
    """A section's ``host``: an IP address, loopback unless ``allow_remote`` (``what`` it would do)."""
    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise FieldError("host", f"expected an IP address (not a name), got {host!r}") from None
    if not addr.is_loopback and not allow_remote:
        raise FieldError("host", f"{host} is not loopback: set allow_remote: true {what}")


@dataclass(frozen=True, slots=True)
class LiveConfig:
    """``telemetry.live``: the live streams, each off unless configured."""

    plotjuggler: Annotated[
        PlotJugglerConfig | None, Key("a PlotJuggler UDP JSON stream from ndod's service process; null: off")
    ] = None


def parse_live(d: Any, path: str = "telemetry.live") -> PlotJugglerConfig | None:
    return load(LiveConfig, d, path).plotjuggler


class PlotJugglerStream:
    def __init__(self, cfg: PlotJugglerConfig, ring: Ring) -> None:
        self.cfg = cfg
        self.ring = ring
        self.sock = socket.socket(socket.AF_INET6 if ":" in cfg.host else socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.counters = {"sent": 0, "dropped": 0, "ring_lost": 0}
        self.step = max(1, round(LOOP_RATE_HZ / cfg.rate_hz))

    def run(self, stop: threading.Event) -> None:
        nxt = self.ring.count
        period = max(0.02, 1.0 / self.cfg.rate_hz)
        dest = (self.cfg.host, self.cfg.port)
        while not stop.wait(period):
            rows, nxt, lost = self.ring.read(nxt)
            self.counters["ring_lost"] += int(lost)
            for r in rows[:: self.step]:
                row = dict(zip(COLUMNS, r.tolist(), strict=True))
                row["timestamp"] = row["t"]
                try:
                    self.sock.sendto(json.dumps(row).encode(), dest)
                    self.counters["sent"] += 1
                except (BlockingIOError, OSError):  # a full socket buffer, nobody listening: drop, count
                    self.counters["dropped"] += 1

    def start(self, stop: threading.Event) -> None:
        threading.Thread(target=self.run, args=(stop,), name="ndod-plotjuggler", daemon=True).start()


__all__ = ["LOOP_RATE_HZ", "LiveConfig", "PlotJugglerConfig", "PlotJugglerStream", "parse_live"]
