from __future__ import annotations

from pathlib import Path

import pytest

from ndoarm.config import load_yaml
from ndoarm.control.gains import parse_controller
from ndoarm.control.model import ArmParams
from ndoarm.control.params import parse_arm, parse_hbar

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


@pytest.fixture(scope="session")
def paper_arm() -> ArmParams:
    return parse_arm(load_yaml(CONFIGS / "paper-sim.yaml")["arm"])


@pytest.fixture(scope="session")
def platform_arm() -> ArmParams:
    return parse_arm(load_yaml(CONFIGS / "platform.yaml")["arm"])


@pytest.fixture(scope="session")
def paper_cfg():
    d = load_yaml(CONFIGS / "paper-sim.yaml")
    return parse_controller(d["controller"], hbar=parse_hbar(d["model_error"]))
