from __future__ import annotations

import zlib

import numpy as np
import pytest
from hypothesis import settings

from ndoarm.config import load_yaml
from ndoarm.control.gains import parse_controller
from ndoarm.control.model import ArmParams
from ndoarm.control.params import parse_arm, parse_hbar
from ndoarm.sim.config import SimConfig

from .support import CONFIGS, ROOT, Rig

__all__ = ["CONFIGS", "ROOT"]  # the paths, for the modules that import them from here

# hypothesis draws new examples each run (and keeps its failures in .hypothesis/): a failure prints the
# @reproduce_failure blob that replays it exactly. In CI hypothesis's own "ci" profile is active instead:
# derandomized, so every run tries the same examples.
settings.register_profile("ndoarm", print_blob=True)
if settings.get_current_profile_name() == "default":
    settings.load_profile("ndoarm")


@pytest.fixture
def rng(request) -> np.random.Generator:
    """A generator seeded from the test's id (zlib.crc32, not hash(): Python randomizes str hashes per
    process), the seed printed: a failure replays, whichever tests run with it."""
    seed = zlib.crc32(request.node.nodeid.encode())
    print(f"seed {seed} ({request.node.nodeid})")
    return np.random.default_rng(seed)


@pytest.fixture
def rig():
    """``rig(sim=None, wait_all=True, **Rig's options)``: a started Rig, closed after the test."""
    made: list[Rig] = []

    def make(sim: SimConfig | None = None, wait_all: bool = True, **kw) -> Rig:
        r = Rig(sim or SimConfig(pace="lockstep", q0=(0.0, 0.0, 0.0)), **kw).start(wait_all)
        made.append(r)
        return r

    yield make
    for r in made:
        r.close()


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
