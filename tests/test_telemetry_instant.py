"""Each telemetry row pairs its replies with the reference of the instant they measured (issue 25, 1).

The reply read in cycle k answers cycle k-1's command: it is the arm's angle at t_{k-1}. A row's
``q - q_ref`` (this cycle's reference) is then dominated by T qd_ref; ``q - q_ref_meas`` (the reference
of cycle k-1) is the tracking error. Checked two ways against the embedded simulated arm, whose ground
truth is known: the column equals the previous row's reference, and the reply equals the arm's true
angle at t_{k-1} to within the reply's rounding (and not at t_k). Deterministic: replies pacing, the
arm in lockstep, one thread, no wall clock."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ndoarm.daemon import Daemon, load_config
from ndoarm.daemon.requests import Request
from ndoarm.daemon.safety import State
from ndoarm.logs import setup as setup_logs
from ndoarm.motor.dbcgen import codec_for_config
from ndoarm.motor.joints import reply_lsb
from ndoarm.sim.embedded import EmbeddedBus
from ndoarm.sim.server import TRUTH_COLUMNS, SimArm
from ndoarm.telemetry import COLUMNS, CsvWriter, load_recording
from ndoarm.telemetry.files import TRUTH_NEEDS
from ndoarm.trajectory import Sinusoid, sample_sinusoid

from .conftest import CONFIGS

LOG = setup_logs("warning", json=True)
_chan = itertools.count()
# the platform motors' replies: 16 bits over +-12.5 rad, gear ratio 1 (configs/platform.yaml)
LSB = 25.0 / 65535
FLOOR = LSB / math.sqrt(12)  # the rms of a uniform rounding error of one LSB

Q = [COLUMNS.index(f"q{j}") for j in (1, 2, 3)]
QREF = [COLUMNS.index(f"q_ref{j}") for j in (1, 2, 3)]
QMEAS = [COLUMNS.index(f"q_ref_meas{j}") for j in (1, 2, 3)]
K, TT, STATE = COLUMNS.index("k"), COLUMNS.index("t"), COLUMNS.index("state")


@pytest.fixture(scope="module")
def run():
    """The embedded arm (configs/sim.yaml, unthrottled) through 3 s of the paper trajectory: the rows
    and the arm's ground truth."""
    cfg = load_config(CONFIGS / "sim.yaml")
    cfg = replace(
        cfg,
        timing=replace(cfg.timing, throttle=False),
        bus=replace(cfg.bus, channel=f"tel-instant-{next(_chan)}"),
    )
    codec = codec_for_config(cfg.path, cfg.joints)
    bus = EmbeddedBus(cfg.bus.channel, lambda b: SimArm(cfg.arm, cfg.joints, codec, cfg.sim, b))
    d = Daemon(cfg, bus, codec, LOG)
    d.add_trajectory(sample_sinusoid("paper3", Sinusoid(), 3.0, d.T))
    seen = {"started": False, "ran": False}

    def script(d: Daemon) -> None:  # the requests, from the loop's own thread at chosen cycles
        if d.k == 20:
            d.requests.put(Request("enable", {}))
        elif d.state == State.HOLD and not seen["started"]:
            seen["started"] = True
            q0 = d.motion.hold_q
            plan, n = d.store.plan("paper3", q0)
            d.requests.put(Request("start", {"plan": plan, "approach_n": n, "name": "paper3", "from_q": q0}))
        elif d.state == State.RUNNING:
            seen["ran"] = True
        elif seen["ran"] and d.state == State.HOLD:
            d.request_shutdown("test done")

    d.on_cycle = script
    try:
        d.run(max_cycles=20_000)
    finally:
        bus.shutdown()
    assert seen["ran"] and d.state != State.FAULT, d.fault_reason
    rows, _, lost = d.ring.read(0)
    assert lost == 0
    truth = np.array(bus.arm.truth)
    return rows, truth, d.T, reply_lsb(cfg.joints)[0]


def test_the_measured_instant_reference_is_the_previous_rows_reference(run):
    rows, *_ = run
    assert np.all(np.diff(rows[:, K]) == 1)
    assert np.isnan(rows[0, QMEAS]).all()  # no reference before the first cycle
    assert np.array_equal(rows[1:][:, QMEAS], rows[:-1][:, QREF], equal_nan=True)


def test_replies_are_the_true_angle_one_period_earlier(run):
    rows, truth, T, lsb = run
    assert lsb == pytest.approx((LSB, LSB, LSB))
    running = rows[:, STATE] == int(State.RUNNING)
    n = np.rint(rows[running, TT] / T).astype(int)  # the row's cycle
    tn = np.rint(truth[:, 0] / T).astype(int)  # the arm's period index (lockstep: one per cycle)
    assert np.all(np.diff(tn) == 1)
    q_true = truth[:, [TRUTH_COLUMNS.index(f"q{j}") for j in (1, 2, 3)]]
    q = rows[running][:, Q]
    at_meas = q_true[n - 1 - tn[0]]  # the arm at t_{k-1}, the instant of q_ref_meas
    at_row = q_true[n - tn[0]]  # the arm at t_k, the instant of q_ref
    print("max |reply - q_true(t_k-1)| (rad)", np.abs(q - at_meas).max(axis=0), "LSB", LSB)
    assert np.abs(q - at_meas).max() <= 0.5 * LSB * (1 + 1e-6)  # rounding only
    assert np.abs(q - at_row).max() > 2 * LSB  # the other instant is told apart (T max|qd| ~ 3 LSB)


def test_the_measured_instant_error_is_the_rounding_floor(run):
    rows, truth, T, _ = run
    running = rows[:, STATE] == int(State.RUNNING)
    t = rows[:, TT]
    steady = running & (t >= t[running][0] + 1.0)  # the approach, then the trajectory's first second
    e_meas = (rows[:, Q] - rows[:, QMEAS])[steady]
    e_row = (rows[:, Q] - rows[:, QREF])[steady]
    tn0 = round(truth[0, 0] / T)
    q_true = truth[np.rint(t[steady] / T).astype(int) - tn0][:, 1:4]  # the arm at t_k
    e_true = q_true - rows[steady][:, QREF]
    rms = {k: np.sqrt(np.mean(e**2, axis=0)) for k, e in (("meas", e_meas), ("row", e_row), ("true", e_true))}
    print("rms after 1 s (rad):", rms, "floor LSB/sqrt(12)", FLOOR)
    assert np.all(rms["meas"] <= 2 * FLOOR)
    assert np.all(rms["row"] > 3 * rms["meas"])  # the one-period lag the old figure showed
    assert np.all(rms["true"] < rms["meas"])  # the replies' rounding on top of the true error


def test_a_recording_without_the_column_reads_with_the_previous_rows_reference(tmp_path):
    legacy = [c for c in COLUMNS if not c.startswith("q_ref_meas")]
    rows = np.zeros((5, len(legacy)))
    rows[:, 0] = [0, 1, 2, 4, 5]  # cycle 3 lost
    rows[:, legacy.index("q_ref1")] = [0.1, 0.2, 0.3, 0.5, 0.6]
    p = tmp_path / "old.csv"
    np.savetxt(p, rows, delimiter=",", header=",".join(legacy), comments="", fmt="%.9g")
    d = load_recording(p)
    assert tuple(d) == COLUMNS
    np.testing.assert_array_equal(d["q_ref_meas1"], [np.nan, 0.1, 0.2, np.nan, 0.5])
    w = CsvWriter(tmp_path / "new.csv")  # a recording of today's columns reads back as written
    w.write(np.arange(2 * len(COLUMNS), dtype=float).reshape(2, -1))
    w.close()
    i = COLUMNS.index("q_ref_meas3")
    np.testing.assert_array_equal(load_recording(w.path)["q_ref_meas3"], [i, len(COLUMNS) + i])


def test_watch_shows_the_error_against_the_reference_of_the_replys_instant():
    from rich.console import Console

    from ndoarm.cli.watch import render

    joint = {"name": "yaw", "q": 1.0, "q_ref": 1.002, "q_ref_meas": 1.001, "homing_homed": True, "fault": 0}
    st = {"state": "RUNNING", "fault": "", "t": 1.0, "pacing": "replies", "controller": "c", "trajectory": ""}
    console = Console(width=120, record=True)
    console.print(render({**st, "joints": [joint]}, None))
    row = next(line for line in console.export_text().splitlines() if line.startswith("yaw"))
    assert "-1.00" in row and "-2.00" not in row  # e (mrad) = q - q_ref_meas


def test_watch_shows_no_error_where_nothing_tracks_a_reference():
    """After `disable` the shoulder sags: IDLE (and FAULT) track no reference, so the last one is not
    shown against the sagging arm as an error (it showed e = -198.68 mrad)."""
    from rich.console import Console

    from ndoarm.cli.watch import render

    joint = {"name": "shoulder", "q": -1.3987, "q_ref": -1.2, "q_ref_meas": -1.2, "homing_homed": True}
    st = {"fault": "", "t": 1.0, "pacing": "replies", "controller": "c", "trajectory": ""}
    for state, shown in (("IDLE", False), ("FAULT", False), ("HOLD", True)):
        console = Console(width=120, record=True)
        console.print(render({**st, "state": state, "joints": [{**joint, "fault": 0}]}, None))
        row = next(line for line in console.export_text().splitlines() if line.startswith("shoulder"))
        assert ("-198.70" in row) == shown and ("-1.2000" in row) == shown, (state, row)


def _synthetic(tmp_path, n: int = 2000, T: float = 1e-3):
    """A recording whose arm follows q_d = sin t exactly, read one period late as the loop reads it, and
    the matching ground truth (the arm's angle at each period)."""
    t = np.arange(n) * T
    rows = np.zeros((n, len(COLUMNS)))
    rows[:, K], rows[:, TT], rows[:, STATE] = np.arange(n), t, int(State.RUNNING)
    for j in range(3):
        rows[:, QREF[j]] = np.sin(t)
        rows[:, QMEAS[j]] = np.sin(t - T)
        rows[:, Q[j]] = np.sin(t - T) + 1e-5  # the reply: the angle at t - T, off by a little
    w = CsvWriter(tmp_path / "r.csv")
    w.write(rows)
    w.close()
    truth = np.zeros((n, len(TRUTH_COLUMNS)))
    truth[:, 0] = t
    truth[:, 1:4] = np.sin(t)[:, None] + 2e-5  # the true angle, off by a little more
    tp = tmp_path / "truth.csv"
    np.savetxt(tp, truth, delimiter=",", header=",".join(TRUTH_COLUMNS), comments="", fmt="%.12g")
    return w.path, tp


def test_error_png_is_the_measured_instant_error_and_the_ground_truths(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ndoarm.telemetry import plot_recording

    rec, truth = _synthetic(tmp_path)
    seen: dict[str, list] = {}
    real = plt.Figure.savefig

    def spy(fig, path, *a, **k):
        seen[Path(path).name] = [{ln.get_label(): ln.get_ydata() for ln in ax.get_lines()} for ax in fig.axes]
        return real(fig, path, *a, **k)

    monkeypatch.setattr(plt.Figure, "savefig", spy)
    plot_recording(rec, tmp_path / "plots")
    (lines,) = {tuple(ax) for ax in seen["error.png"]}
    assert len(lines) == 1
    for ax in seen["error.png"]:
        (e,) = ax.values()
        np.testing.assert_allclose(e, 1e-5, atol=1e-8)  # %.9g rows; not the 1 ms lag (~1e-3)
    plot_recording(rec, tmp_path / "plots", truth=truth)
    for ax in seen["error.png"]:
        e, e_true = ax.values()
        np.testing.assert_allclose(e, 1e-5, atol=1e-8)
        np.testing.assert_allclose(e_true, 2e-5, atol=1e-8)
    from ndoarm.cli import main as ndoctl

    assert ndoctl(["plot", str(rec), "--out", str(tmp_path / "p"), "--truth", str(truth)]) == 0
    assert len(next(iter(seen["error.png"])).values()) == 2
    assert ndoctl(["plot", str(rec), "--out", str(tmp_path / "p"), "--truth", str(rec)]) == 2  # not a truth
    assert set(TRUTH_NEEDS) <= set(TRUTH_COLUMNS)  # what the reader asks of what the arm writes


def test_ndod_refuses_ground_truth_without_an_embedded_arm(tmp_path):
    from ndoarm.daemon.main import main as ndod

    assert ndod(["--config", str(CONFIGS / "vcan.yaml"), "--ground-truth", str(tmp_path / "t.csv")]) == 2
    assert not (tmp_path / "t.csv").exists()


def test_the_offline_trace_of_a_recording_pairs_the_same_instants(run):
    from ndoarm.offline.recording import trace_from_recording

    rows, _, T, _ = run
    d = {c: rows[:, i] for i, c in enumerate(COLUMNS)}
    running = rows[:, STATE] == int(State.RUNNING)
    t = rows[running, TT]
    tr = trace_from_recording(d, "ndo-bgftsmc", t[0], t[-1], T)  # re-timed: q(t) is the state at t
    e_meas = (rows[:, Q] - rows[:, QMEAS])[running]  # row k: the state at t_{k-1}
    np.testing.assert_allclose((tr.q - tr.q_ref)[:-1], e_meas[1:], rtol=0, atol=1e-12)


def test_an_mcap_recording_without_the_column_reads_with_the_previous_rows_reference(tmp_path):
    import json

    from mcap.writer import Writer

    from ndoarm.telemetry.mcapfile import TOPIC
    from ndoarm.telemetry.ring import LEGACY_COLUMNS

    p = tmp_path / "old.mcap"
    with p.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="ndoarm")
        sid = w.register_schema("ndod.Telemetry", "jsonschema", b"{}")
        ch = w.register_channel(TOPIC, "json", sid)
        for k in (0, 1, 2):
            row = dict.fromkeys(LEGACY_COLUMNS, 0.0) | {"k": k, "t": k * 1e-3, "q_ref2": 0.1 * k}
            w.add_message(ch, log_time=k, data=json.dumps(row).encode(), publish_time=k)
        w.finish()
    d = load_recording(p)
    assert tuple(d) == COLUMNS
    np.testing.assert_array_equal(d["q_ref_meas2"], [np.nan, 0.0, 0.1])


def test_q_ref_meas_follows_each_replys_age_and_is_nan_where_no_reference_was_in_force():
    """Review finding: q_ref_meas was the previous cycle's reference for every joint, also for a joint
    whose reply was missing or stale (its q measured an older instant: an error of qd T per cycle of
    age). Per joint it is the reference of the cycle its reply answers (k-1-age when no deadline was
    skipped: daemon/feedback.py's stamp); NaN before any reference, or beyond the kept
    history. And enabling makes the held pose the reference of that cycle (it was the last session's)."""
    from ndoarm.control.controllers import RefSample
    from ndoarm.daemon.motion import REF_HISTORY, Motion

    m = Motion(1e-3)
    m.measured([4, 4, 4])  # read at cycle 5: the replies answer cycle 4
    assert all(math.isnan(x) for x in m.ref_meas_q)  # no reference yet
    m.hold((0.1, 0.2, 0.3), k=5)  # enabled at cycle 5
    held = (0.1, 0.2, 0.3)

    def ref_at(kk: int, j: int) -> float:  # cycle 5: the hold; then 0.1 + 0.01 k on every joint
        return math.nan if kk < 5 else held[j] if kk == 5 else 0.1 + 0.01 * kk

    ages = [0, 1, 2]
    for k in range(6, 20):
        m.measured([k - 1 - a for a in ages])  # read at k: a reply of age a answers k - 1 - a
        for j in range(3):
            want, got = ref_at(k - 1 - ages[j], j), m.ref_meas_q[j]
            assert (math.isnan(got) and math.isnan(want)) or got == want, (k, j, got, want)
        m.governed(k, RefSample((0.1 + 0.01 * k,) * 3, (0.0,) * 3, (0.0,) * 3))
    m.measured([19, 19 - REF_HISTORY, -81])  # 19: kept; 11: beyond the history; -81: never
    assert m.ref_meas_q[0] == 0.1 + 0.01 * 19 and all(math.isnan(x) for x in m.ref_meas_q[1:])
