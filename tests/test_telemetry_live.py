"""Live telemetry and MCAP recordings: a PlotJuggler UDP JSON stream from the service process (opt-in,
loopback unless allowed, bounded, counted), and `ndoctl record ... FILE.mcap` read back and plotted."""

from __future__ import annotations

import json
import socket
import time

import pytest

from ndoarm.cli import main as ndoctl
from ndoarm.config import ConfigError
from ndoarm.telemetry import COLUMNS, load_recording
from ndoarm.telemetry.live import parse_live

from .test_ipc import Ndod, run


def test_the_stream_goes_to_loopback_unless_allowed():
    assert parse_live(None) is None
    assert parse_live({"plotjuggler": {}}).port == 9870
    with pytest.raises(ConfigError, match=r"telemetry.live.plotjuggler.host: 10.0.0.5 is not loopback"):
        parse_live({"plotjuggler": {"host": "10.0.0.5"}})
    assert parse_live({"plotjuggler": {"host": "10.0.0.5", "allow_remote": True}}).host == "10.0.0.5"
    with pytest.raises(ConfigError, match=r"plotjuggler.port: expected a UDP port"):
        parse_live({"plotjuggler": {"port": 0}})


def test_plotjuggler_receives_json_rows_while_the_arm_runs(tmp_path, capsys):
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(5.0)
    port = rx.getsockname()[1]
    d = Ndod(
        tmp_path,
        throttle=True,
        yaml=f"telemetry: {{live: {{plotjuggler: {{port: {port}, rate_hz: 100}}}}}}\n",
    )
    try:
        assert run(capsys, d.ctl("enable"))[0] == 0
        got = []
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            got.append(json.loads(rx.recv(65536)))
        _rc, out, _ = run(capsys, d.ctl("stats", "--json"))
        live = json.loads(out)["result"]["telemetry_live"]
    finally:
        d.stop()
        rx.close()
    assert set(COLUMNS) <= set(got[0]) and "timestamp" in got[0]
    assert 50 <= len(got) <= 200, len(got)  # ~100 rows a second, decimated from the loop's 1000
    ts = [g["timestamp"] for g in got]
    assert ts == sorted(ts) and got[-1]["state"] == 1.0  # HOLD
    assert live["sent"] >= len(got) and live["dropped"] == 0


def test_an_mcap_recording_reads_back_and_plots(tmp_path, capsys):
    d = Ndod(tmp_path, throttle=True)
    out = tmp_path / "run.mcap"
    try:
        assert run(capsys, d.ctl("enable"))[0] == 0
        rc, _text, err = run(capsys, d.ctl("record", "run", str(out), "--duration", "1.0"))
        assert rc == 0, err
    finally:
        d.stop()
    rec = load_recording(out)
    assert len(rec["t"]) > 500 and set(rec) == set(COLUMNS)
    assert (rec["state"] == 1.0).all()
    assert ndoctl(["plot", str(out), "--out", str(tmp_path / "plots")]) == 0
