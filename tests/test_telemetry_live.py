"""Live telemetry and MCAP recordings: a PlotJuggler UDP JSON stream from the service process (opt-in,
loopback unless allowed, bounded, counted), and `ndoctl record ... FILE.mcap` read back and plotted."""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import pytest

from ndoarm.cli import main as ndoctl
from ndoarm.config import ConfigError
from ndoarm.telemetry import COLUMNS, load_recording
from ndoarm.telemetry.live import parse_live

from .support import Ndod, run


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


def test_plots_name_the_joints_shade_the_phases_and_mark_the_budget(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ndoarm.telemetry import CsvWriter, plot_recording

    rows = []
    for k in range(3000):
        state = 1.0 if k < 1000 else 2.0 if k < 2500 else 3.0
        r = [0.0] * len(COLUMNS)
        r[0], r[1], r[2], r[4] = k, k * 1e-3, state, 300.0 + (k % 50)
        rows.append(r)
    w = CsvWriter(tmp_path / "r.csv")
    w.write(rows)
    w.close()
    seen: dict[str, list] = {}
    real = plt.Figure.savefig

    def spy(fig, path, *a, **k):
        def legend(ax):
            return [p.get_label() for p in ax.get_legend().get_patches()] if ax.get_legend() else []

        seen[Path(path).name] = [
            (
                ax.get_ylabel(),
                legend(ax),
                [t.get_text() for t in ax.texts],
                [ln.get_label() for ln in ax.get_lines()],
            )
            for ax in fig.axes
        ]
        return real(fig, path, *a, **k)

    monkeypatch.setattr(plt.Figure, "savefig", spy)
    plot_recording(tmp_path / "r.csv", tmp_path / "plots")
    axes = seen["tracking.png"]
    assert [a[0] for a in axes] == ["yaw (rad)", "shoulder (rad)", "elbow (rad)"]
    assert {"HOLD", "RUNNING", "STOPPING"} <= set(axes[0][1])
    late, comp = seen["timing.png"]
    assert "replies pacing" in " ".join(late[2])  # no lateness recorded: said why
    assert any("1 ms budget" in x for x in comp[3]) and any(x.startswith("p99") for x in comp[3])
