"""A misspelt section must not be ignored (issue 13: `saftey:` left the default limits in force)."""

from __future__ import annotations

import pytest

from ndoarm.config import ConfigError, load_yaml
from ndoarm.daemon import load_config

from .conftest import CONFIGS


def test_an_unknown_top_level_key_is_an_error_naming_it_and_the_allowed_ones(tmp_path):
    p = tmp_path / "typo.yaml"
    p.write_text(f"extends: {CONFIGS / 'sim.yaml'}\nsaftey: {{torque_limit: [1, 1, 1]}}\n")
    with pytest.raises(
        ConfigError, match=r"typo\.yaml: saftey: unknown top-level key \(allowed: .*safety"
    ) as e:
        load_config(p)
    assert "arm" in str(e.value) and "timing" in str(e.value)


def test_every_shipped_config_uses_known_keys_only():
    for p in sorted(CONFIGS.glob("*.yaml")):
        load_yaml(p)  # raises on an unknown key


def test_a_key_given_twice_is_an_error_naming_it_and_its_lines(tmp_path):
    """YAML takes the last of two equal keys without a word: a limit set twice (the second one a
    leftover) would run with whichever came last."""
    p = tmp_path / "twice.yaml"
    p.write_text(
        f"extends: {CONFIGS / 'sim.yaml'}\n"
        "safety:\n  torque_limit: [1, 1, 1]\n  max_speed: [1, 1, 1]\n  torque_limit: [9, 9, 9]\n"
    )
    with pytest.raises(ConfigError, match=r"twice\.yaml: torque_limit: given twice \(lines 3 and 5\)"):
        load_config(p)


def test_a_trajectory_point_with_a_key_given_twice_is_refused(tmp_path):
    from ndoarm.trajectory import TrajectoryError
    from ndoarm.trajectory.files import load_waypoints

    p = tmp_path / "twice.yaml"
    p.write_text("points:\n  - {t: 0, q: [0, 0, 0]}\n  - {t: 1, q: [0.2, 0, 0], q: [2.0, 0, 0]}\n")
    with pytest.raises(
        TrajectoryError, match=r"twice\.yaml: not valid YAML: q: given twice \(line 3, columns 12 and 28\)"
    ):
        load_waypoints(p)
