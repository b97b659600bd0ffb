"""`make demo`'s job: ndod with the embedded simulated arm, driven by ndoctl, paper trajectory."""

from __future__ import annotations

import json
import math

from ndoarm.demo import main as demo

# the platform motors' replies: 16 bits over +-12.5 rad at gear ratio 1 (configs/platform.yaml)
LSB = 25.0 / 65535


def test_demo_prints_metrics_and_writes_plots(tmp_path, capsys):
    assert demo([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "tracking of the paper trajectory" in out and "replies" in out
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["samples"] > 10000
    assert [j["name"] for j in m["joints"]] == ["yaw", "shoulder", "elbow"] and m["units"]["e"] == "rad"
    for j in m["joints"]:
        assert j["steady_p95_abs_e"] < 0.01 and j["steady_rms_e"] <= j["steady_p95_abs_e"] < j["max_abs_e"]
        # issue 25: the measured-instant error, at the replies' rounding floor (not T qd_ref, ~6x it)
        assert j["steady_rms_e"] <= 2 * LSB / math.sqrt(12), j
        # the ground truth: paired with each reply's instant to within its rounding, and shown
        assert j["reply_minus_true_max_abs"] <= 0.5 * LSB * (1 + 1e-6), j
        assert 0 < j["true_steady_rms_e"] < j["steady_rms_e"], j
    assert {"e", "e_true"} <= set(m["notes"]) and m["units"]["e_true"] == "rad"
    assert "e_true = q_true - q_ref" in out and (tmp_path / "truth.csv").stat().st_size > 0
    assert 0 < m["timing"]["compute_median_us"] <= m["timing"]["compute_p99_us"]
    # issue 25 item 2: the embedded arm's time apart from ndod's own
    assert "ndod compute per cycle" in out and "simulated arm per cycle" in out
    assert 0 < m["timing"]["arm_median_us"] <= m["timing"]["arm_p99_us"] <= m["timing"]["arm_max_us"]
    for name in ("tracking", "error", "torque", "disturbance", "timing"):
        assert (tmp_path / f"{name}.png").stat().st_size > 5000
