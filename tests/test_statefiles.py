"""The state files ndod reads at start (issue 23, finding 7): calibration-<channel>.json and
gains-<channel>.yaml. A bad one (too deep, too large, a FIFO, a device, a symlink out of the state
directory, not JSON / YAML, not for this arm) is reported, set aside as <name>.bad-<UTC date-time>, and
ndod starts uncalibrated or with its config's gains: no crash, no hang."""

from __future__ import annotations

import contextlib
import os
import re
import threading
from pathlib import Path
from typing import Any

import pytest

from ndoarm.daemon import load_config
from ndoarm.daemon.calstore import calibration_path
from ndoarm.daemon.calstore import load as load_calibration
from ndoarm.daemon.gains import as_section, gains_path, load_saved
from ndoarm.daemon.main import load_state
from ndoarm.daemon.statefile import MAX_BYTES, MAX_DEPTH, nesting_depth

from .conftest import CONFIGS
from .support import Ndod

CHANNEL = "can7"
NAMES = ["yaw", "shoulder", "elbow"]
HANG_S = 10.0  # a reader that blocks on a FIFO never returns; this is how long the test gives it


class Log:
    """The calls a structlog logger gets, by level."""

    def __init__(self) -> None:
        self.events: list[tuple[str, str, dict[str, Any]]] = []

    def _rec(self, level: str) -> Any:
        return lambda event, **kw: self.events.append((level, event, kw))

    def __getattr__(self, level: str) -> Any:
        return self._rec(level)

    def warnings(self) -> list[tuple[str, dict[str, Any]]]:
        return [(e, kw) for lvl, e, kw in self.events if lvl == "warning"]


def _bounded(fn: Any, *args: Any) -> Any:
    """fn(*args) in a thread: its result, or AssertionError if it does not return within HANG_S."""
    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out["value"] = fn(*args)
        except BaseException as exc:  # the test reports it
            out["error"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(HANG_S)
    if t.is_alive():
        raise AssertionError(f"{getattr(fn, '__name__', fn)} did not return within {HANG_S:g} s (hangs)")
    if "error" in out:
        raise out["error"]
    return out["value"]


def _unblock(fifo: Path) -> None:
    """Give a reader blocked on the FIFO its end of file (the pre-fix code blocks in open)."""
    with contextlib.suppress(OSError):
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))


def _set_aside(d: Path, name: str) -> list[Path]:
    return [p for p in d.iterdir() if re.fullmatch(re.escape(name) + r"\.bad-\d{8}T\d{6}Z(-\d+)?", p.name)]


def _warned(log: Log, path: Path, what: str) -> dict[str, Any]:
    for _, kw in log.warnings():
        if kw.get("path") == str(path) and what in kw.get("error", ""):
            return kw
    raise AssertionError(f"no warning naming {path} and {what!r}: {log.events}")


def test_a_calibration_file_of_100000_brackets_is_set_aside(tmp_path):
    p = calibration_path(tmp_path, CHANNEL)
    p.write_text("[" * 100_000)
    log = Log()
    assert _bounded(load_calibration, p, NAMES, log) is None
    kw = _warned(log, p, f"larger than {MAX_BYTES} bytes")  # 100,000 bytes: the size bound comes first
    assert not p.exists() and len(moved := _set_aside(tmp_path, p.name)) == 1
    assert kw["moved_to"] == str(moved[0]) and moved[0].read_text() == "[" * 100_000
    p.write_text("[" * 60_000)  # within the size bound: the depth bound, before json sees it
    assert _bounded(load_calibration, p, NAMES, log) is None
    _warned(log, p, f"nested more than {MAX_DEPTH} deep")
    assert not p.exists() and len(_set_aside(tmp_path, p.name)) == 2


def test_a_calibration_nested_just_under_the_bound_is_parsed_and_refused_by_content(tmp_path):
    p = calibration_path(tmp_path, CHANNEL)
    p.write_text("[" * MAX_DEPTH + "]" * MAX_DEPTH)
    log = Log()
    assert load_calibration(p, NAMES, log) is None
    _warned(log, p, "expected a mapping")  # a list, not the expected mapping: still set aside
    assert len(_set_aside(tmp_path, p.name)) == 1
    assert nesting_depth('{"a": "[[[[", "b": [[1]]}') == 3  # brackets inside strings do not count


@pytest.mark.parametrize("which", ["calibration", "gains"])
def test_a_fifo_as_a_state_file_does_not_hang(tmp_path, which):
    if which == "calibration":
        p = calibration_path(tmp_path, CHANNEL)
        read = lambda log: _bounded(load_calibration, p, NAMES, log)  # noqa: E731
    else:
        base = load_config(CONFIGS / "platform.yaml").controller
        p = gains_path(tmp_path, CHANNEL)
        read = lambda log: _bounded(load_saved, p, base, log)  # noqa: E731
    os.mkfifo(p)
    log = Log()
    try:
        assert read(log) is None
    finally:
        _unblock(p)
    _warned(log, p, "not a regular file (a FIFO)")
    assert not p.exists() and len(_set_aside(tmp_path, p.name)) == 1


def test_a_symlink_out_of_the_state_directory_is_refused_one_inside_is_read(tmp_path):
    state = tmp_path / "state"
    state.mkdir()
    outside = tmp_path / "elsewhere.json"
    outside.write_text('{"joints": [{"name": "yaw", "offset": 0.1}, {"name": "shoulder", "offset": 0.2},'
                       ' {"name": "elbow", "offset": 0.3}]}')  # fmt: skip
    p = calibration_path(state, CHANNEL)
    p.symlink_to(outside)
    log = Log()
    assert load_calibration(p, NAMES, log) is None
    _warned(log, p, "a symlink to")
    assert outside.exists() and not p.is_symlink() and len(_set_aside(state, p.name)) == 1
    inside = state / "kept.json"
    inside.write_text(outside.read_text())
    p.symlink_to(inside)
    got = load_calibration(p, NAMES, Log())
    assert got is not None and [j["offset"] for j in got] == [0.1, 0.2, 0.3]


def test_an_oversized_or_undecodable_gains_file_is_set_aside(tmp_path):
    base = load_config(CONFIGS / "platform.yaml").controller
    p = gains_path(tmp_path, CHANNEL)
    p.write_text("# padding\n" * (MAX_BYTES // 10 + 1) + "controller: {reaching: {k1: 0.4}}\n")
    log = Log()
    assert load_saved(p, base, log) is None
    _warned(log, p, f"larger than {MAX_BYTES} bytes")
    p.write_bytes(b"controller: {reaching: {k1: \xff}}\n")
    assert load_saved(p, base, log) is None
    _warned(log, p, "not UTF-8")
    p.write_text("controller: {reaching: {k1: [1e300, 0.3, 0.1]}}\n")  # a value out of its bound
    assert load_saved(p, base, log) is None
    _warned(log, p, "controller.reaching.k1[0]")
    assert not p.exists() and len(_set_aside(tmp_path, p.name)) == 3


def test_start_up_loading_of_bad_files_gives_uncalibrated_and_the_configs_gains(tmp_path):
    cfg = load_config(CONFIGS / "platform.yaml")
    cal, gp = calibration_path(tmp_path, CHANNEL), gains_path(tmp_path, CHANNEL)
    cal.write_text("[" * 100_000)
    os.mkfifo(gp)
    log = Log()
    try:
        out_cfg, stored, cal_path = _bounded(load_state, tmp_path, cfg, CHANNEL, log)
    finally:
        _unblock(gp)
    assert stored is None and cal_path == cal
    assert as_section(out_cfg.controller) == as_section(cfg.controller)
    assert len(_set_aside(tmp_path, cal.name)) == 1 and len(_set_aside(tmp_path, gp.name)) == 1
    assert {e for e, _ in log.warnings()} >= {"calibration_set_aside", "gains_set_aside"}
    assert load_state(None, cfg, CHANNEL, log)[1:] == (None, None)  # nothing persisted: said so
    assert ("warning", "calibration_not_persisted") in {(lvl, e) for lvl, e, _ in log.events}


def test_ndod_starts_with_fifos_as_its_state_files(tmp_path):
    state = tmp_path / "state"
    state.mkdir()
    cal, gp = calibration_path(state, "ndoarm-sim"), gains_path(state, "ndoarm-sim")
    os.mkfifo(cal)
    os.mkfifo(gp)
    d = None
    try:
        d = Ndod(tmp_path, args=("--state-dir", str(state)))  # READY: every motor answers
        st = d.status()
        assert st["state"] == "IDLE"
    finally:
        for f in (cal, gp):
            _unblock(f)
        if d is not None:
            d.stop()
    log = (tmp_path / "ndod.log").read_text()
    assert '"event": "calibration_set_aside"' in log and '"event": "gains_set_aside"' in log
    assert len(_set_aside(state, cal.name)) == 1 and len(_set_aside(state, gp.name)) == 1


@pytest.mark.parametrize("text", ["", "{", '{"joints": "x"}', "null"])
def test_other_bad_calibrations_are_set_aside_too(tmp_path, text):
    p = calibration_path(tmp_path, CHANNEL)
    p.write_text(text)
    log = Log()
    assert load_calibration(p, NAMES, log) is None and log.warnings()
    assert len(_set_aside(tmp_path, p.name)) == 1


@pytest.mark.parametrize(
    ("body", "named"),
    [
        ('{"joints": [{"name": "yaw", "offset": 0.1, "ofset": 0.2}]}', "joints[0].ofset: unknown key"),
        ('{"joints": [{"name": "yaw", "offset": "0.1"}]}', "joints[0].offset: expected a number"),
        ('{"joints": [{"name": "yaw"}]}', "joints[0].offset: missing"),
        ('{"joint": []}', "joint: unknown key (allowed: joints, written)"),
    ],
)
def test_a_calibration_file_is_checked_by_its_schema_naming_the_key(tmp_path, body, named):
    p = calibration_path(tmp_path, CHANNEL)
    p.write_text(body)
    log = Log()
    assert load_calibration(p, NAMES, log) is None
    _warned(log, p, named)
    assert len(_set_aside(tmp_path, p.name)) == 1


@pytest.mark.parametrize(
    ("body", "named"),
    [
        ("controller: {reaching: {k11: 1}}\n", "controller.reaching.k11: unknown key (allowed: k1, k2"),
        ("controller: {reaching: {k1: -5}}\n", "controller.reaching.k1: expected a number >= 0, got -5"),
        ("contoller: {}\n", "contoller: unknown key (allowed: controller)"),
    ],
)
def test_a_gains_file_is_checked_by_the_controller_schema_naming_the_key(tmp_path, body, named):
    base = load_config(CONFIGS / "sim.yaml").controller
    p = gains_path(tmp_path, CHANNEL)
    p.write_text(body)
    log = Log()
    assert load_saved(p, base, log) is None
    _warned(log, p, named)
    assert len(_set_aside(tmp_path, p.name)) == 1
