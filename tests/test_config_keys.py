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
