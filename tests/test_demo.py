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
    for j in m["joints"]:
        assert j["steady_max_abs_e"] < 0.01
    for name in ("tracking", "error", "torque", "disturbance", "timing"):
        assert (tmp_path / f"{name}.png").stat().st_size > 5000
