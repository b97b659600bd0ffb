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
from typing import Any

from ndoarm.config import ConfigError, check_keys, number, section
from ndoarm.telemetry.ring import COLUMNS, Ring

LOOP_RATE_HZ = 1000.0


@dataclass(frozen=True, slots=True)
class PlotJugglerConfig:
    host: str = "127.0.0.1"
    port: int = 9870  # PlotJuggler's UDP server default
    rate_hz: float = 100.0  # rows sent per second (CHOSEN: smooth plots at ~60 kB/s)
    allow_remote: bool = False


def parse_live(d: Any, path: str = "telemetry.live") -> PlotJugglerConfig | None:
    d = section(d, path, required=False)
    check_keys(d, path, {"plotjuggler"})
    pj = d.get("plotjuggler")
    if pj is None:
        return None
    p = f"{path}.plotjuggler"
    pj = section(pj, p)
    check_keys(pj, p, {"host", "port", "rate_hz", "allow_remote"})
    host = pj.get("host", "127.0.0.1")
    port = pj.get("port", 9870)
    allow = pj.get("allow_remote", False)
    if not isinstance(host, str) or not host:
        raise ConfigError(f"{p}.host", f"expected an IP address, got {host!r}")
    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise ConfigError(f"{p}.host", f"expected an IP address (not a name), got {host!r}") from None
    if not isinstance(allow, bool):
        raise ConfigError(f"{p}.allow_remote", f"expected true or false, got {allow!r}")
    if not addr.is_loopback and not allow:
        raise ConfigError(
            f"{p}.host", f"{host} is not loopback: set allow_remote: true to send telemetry off this host"
        )
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ConfigError(f"{p}.port", f"expected a UDP port 1..65535, got {port!r}")
    return PlotJugglerConfig(host, port, number(pj, "rate_hz", p, 100.0, lo=1.0, hi=LOOP_RATE_HZ), allow)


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
