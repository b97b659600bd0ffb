"""ndoctl as people use it: no tracebacks for bad files or a closed pipe, global options before or after
the verb, --json on every verb."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from ndoarm.cli import main as ndoctl
from ndoarm.errors import TrajectoryError
from ndoarm.trajectory import load_waypoints


def test_a_bom_prefixed_csv_loads(tmp_path):
    p = tmp_path / "excel.csv"
    p.write_bytes(b"\xef\xbb\xbft,q1,q2,q3\n0,0,0,0\n1,0.1,0.1,0.1\n")
    assert load_waypoints(p).q.shape == (2, 3)


def test_a_binary_file_is_one_clear_line(tmp_path, capsys):
    p = tmp_path / "photo.csv"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(TrajectoryError, match=r"photo.csv: not a text file"):
        load_waypoints(p)
    assert ndoctl(["load", str(p), "--socket", str(tmp_path / "none.sock")]) == 2
    err = capsys.readouterr().err
    assert "not a text file" in err and "Traceback" not in err and err.count("\n") == 1


def test_an_unreadable_file_is_one_clear_line(tmp_path, capsys, monkeypatch):
    p = tmp_path / "secret.csv"
    p.write_text("t,q1,q2,q3\n0,0,0,0\n")

    def denied(*a, **k):
        raise PermissionError(13, "Permission denied", str(p))

    monkeypatch.setattr(Path, "open", denied)
    assert ndoctl(["load", str(p), "--socket", str(tmp_path / "none.sock")]) == 2
    err = capsys.readouterr().err
    assert "cannot read" in err and "Permission denied" in err and "Traceback" not in err


def test_plot_of_an_empty_csv_is_one_clear_line(tmp_path, capsys):
    p = tmp_path / "empty.csv"
    p.write_text("")
    assert ndoctl(["plot", str(p)]) == 2
    err = capsys.readouterr().err
    assert "empty" in err and "Traceback" not in err and err.count("\n") == 1


def test_output_into_a_closed_pipe_is_not_a_traceback(monkeypatch, tmp_path):
    class Closed(io.StringIO):
        def write(self, s):
            raise BrokenPipeError(32, "Broken pipe")

    monkeypatch.setattr("sys.stdout", Closed())
    assert ndoctl(["dbc", "generate", "--dir", str(tmp_path)]) == 0


def test_global_options_before_or_after_the_verb_and_json_everywhere(capsys):
    assert ndoctl(["--json", "dbc", "check"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] and out["result"]
    assert ndoctl(["dbc", "check", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ok"]
    rc = ndoctl(["--socket", "/nonexistent/x.sock", "--json", "status"])
    assert rc == 3 and json.loads(capsys.readouterr().out)["error"]["code"] == "no_daemon"
