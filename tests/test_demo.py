"""`make demo`'s job: ndod with the embedded simulated arm, driven by ndoctl, paper trajectory."""

from __future__ import annotations

import json

from ndoarm.demo import main as demo


def test_demo_prints_metrics_and_writes_plots(tmp_path, capsys):
    assert demo([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "tracking of the paper trajectory" in out and "replies" in out
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["samples"] > 10000
    assert [j["name"] for j in m["joints"]] == ["yaw", "shoulder", "elbow"] and m["units"]["e"] == "rad"
    for j in m["joints"]:
        assert j["steady_p95_abs_e"] < 0.01 and j["steady_rms_e"] <= j["steady_p95_abs_e"] < j["max_abs_e"]
    assert 0 < m["timing"]["compute_median_us"] <= m["timing"]["compute_p99_us"]
    # issue 25 item 2: the embedded arm's time apart from ndod's own
    assert "ndod compute per cycle" in out and "simulated arm per cycle" in out
    assert 0 < m["timing"]["arm_median_us"] <= m["timing"]["arm_p99_us"] <= m["timing"]["arm_max_us"]
    for name in ("tracking", "error", "torque", "disturbance", "timing"):
        assert (tmp_path / f"{name}.png").stat().st_size > 5000
