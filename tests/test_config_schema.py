"""The config as one schema (ndoarm/schema.py, config/schema.py): the generated files are current, every
shipped config passes it and carries the editors' line, ``ndoctl config check`` gives every error with
its path, line and column, ``config show`` the effective config, and an absurd value of each bound family
is refused naming its path and its bound. The JSON Schema is checked with an independent validator
(jsonschema), not with the code that wrote it."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from ndoarm import schema
from ndoarm.config import SECTIONS, ConfigError, load_yaml, parse_yaml
from ndoarm.config.schema import section_of
from ndoarm.daemon.config import load_config
from ndoarm.ipc import IpcError
from ndoarm.ipc.requests import validate

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "configs").glob("*.yaml"))
NDOCTL = [sys.executable, "-m", "ndoarm.cli"]


def _validator() -> jsonschema.Draft202012Validator:
    sch = json.loads((ROOT / "configs" / "schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(sch)
    return jsonschema.Draft202012Validator(sch)


def test_the_generated_schema_and_reference_are_current():
    for path, text in schema.generated(ROOT / "configs", ROOT / "docs" / "config.md").items():
        assert path.read_text() == text, f"{path} is stale: run ndoctl config schema --write"


def test_the_loaders_sections_are_the_schemas():
    assert set(SECTIONS) == set(section_of(schema.ConfigFile).fields)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_config_passes_and_names_its_schema_for_editors(path):
    assert path.read_text().splitlines()[0] == schema.EDITOR_LINE
    assert schema.check_file(path) == []
    v = _validator()
    assert list(v.iter_errors(parse_yaml(path.read_text()))) == []  # the file as an editor sees it
    assert list(v.iter_errors(load_yaml(path))) == []  # and after extends


BAD = """extends: sim
safety:
  postion_limits: [[-1, 1], [-1, 1], [-1, 1]]
  velocity_limit: [1, -2, 3]
controller:
  reaching: {k11: 5}
  observer:
    gain: 1e9
timing:
  pacing: fast
"""


def test_config_check_gives_every_error_with_its_path_line_and_column(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(BAD)
    got = {(p["path"], p["line"], p["column"]) for p in schema.check_file(f)}
    assert got == {
        ("safety.postion_limits", 3, 3),
        ("safety.velocity_limit[1]", 4, 23),
        ("controller.reaching.k11", 6, 14),
        ("controller.observer.gain", 8, 5),
        ("timing.pacing", 10, 3),
    }
    msgs = "\n".join(p["message"] for p in schema.check_file(f))
    assert "safety.postion_limits: unknown key (allowed: acceleration_limit" in msgs
    assert "controller.reaching.k11: unknown key (allowed: k1, k2, mu1, mu2, z)" in msgs
    assert "safety.velocity_limit[1]: expected a number > 0 <= 100, got -2" in msgs
    assert "controller.observer.gain: expected a number > 0 <= 10000, got 1000000000.0" in msgs
    assert "timing.pacing: expected one of clock, replies, got 'fast'" in msgs
    v = _validator()  # the JSON Schema refuses the same sections, as an editor would flag them
    assert {e.path[0] for e in v.iter_errors(parse_yaml(BAD))} == {"safety", "controller", "timing"}

    p = subprocess.run([*NDOCTL, "config", "check", str(f)], capture_output=True, text=True)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 5 and lines[0].startswith(f"{f}:3:3: safety.postion_limits: unknown key")


def test_config_check_names_the_file_an_error_comes_from(tmp_path):
    base = tmp_path / "base.yaml"
    base.write_text("extends: sim\nstreaming:\n  holdover_s: 100\n")
    top = tmp_path / "top.yaml"
    top.write_text("extends: base.yaml\ntiming: {spin_s: 0}\n")
    (p,) = schema.check_file(top)
    assert (p["file"], p["line"], p["path"]) == (str(base), 3, "streaming.holdover_s")
    assert "expected a number >= 0.002 <= 2, got 100" in p["message"]


def test_a_check_across_sections_is_reported_after_the_schema_passes(tmp_path):
    f = tmp_path / "x.yaml"
    f.write_text("extends: sim\ncontroller: {torque_limit: [18, 18, 7], reaching: {k1: [1, 1, 300]}}\n")
    (p,) = schema.check_file(f)
    assert p["path"] == "controller.reaching.k1[2]" and "exceeds the torque limit 7 N m" in p["message"]


@pytest.mark.parametrize(
    ("fragment", "named"),
    [  # one absurd value per bound family: its path and its bound
        ("arm: {link_masses: [0.2, 1.0e9, 0.1]}", "arm.link_masses[1]: expected a number >= 0 <= "),
        ("arm: {gravity: 98.1}", "arm.gravity: expected a number >= 0 <= "),
        ("controller: {reaching: {k2: 1.0e300}}", "controller.reaching.k2: k2 (mu1 + mu2 S_MAX^z)"),
        ("controller: {gftsm: {alpha: 1.0e6}}", "controller.gftsm.alpha: expected a number > 0 <= 500, got"),
        ("controller: {rate_hz: 1.0e6}", "controller.rate_hz: expected a number >= 1 <= 20000, got"),
        ("safety: {velocity_limit: 1.0e9}", "safety.velocity_limit: expected a number > 0 <= "),
        ("safety: {stop_time_s: 1.0e9}", "safety.stop_time_s: expected a number >= 0.01 <= "),
        ("timing: {spin_s: 5}", "timing.spin_s: expected a number >= 0 <= 0.001, got 5"),
        ("streaming: {max_step: 3}", "streaming.max_step: expected a number > 0 <= 0.5, got 3"),
        ("telemetry: {live: {plotjuggler: {rate_hz: 1.0e5}}}", "plotjuggler.rate_hz: expected a number >= 1"),
        ("telemetry: {ring_size: 5}", "telemetry.ring_size: expected an integer 1000..4194304, got 5"),
    ],
)
def test_an_absurd_value_of_each_bound_family_is_refused_with_its_path_and_bound(tmp_path, fragment, named):
    f = tmp_path / "x.yaml"
    f.write_text(f"extends: sim\n{fragment}\n")
    problems = schema.check_file(f)
    assert problems, fragment
    assert named in problems[0]["message"], problems
    with pytest.raises(ConfigError, match=re.escape(named)):
        load_config(f)


@pytest.mark.parametrize(
    ("fragment", "named"),
    [
        ("safety: {postion_limits: [[-1, 1], [-1, 1], [-1, 1]]}", "safety.postion_limits: unknown key"),
        ("controller: {reaching: {k11: 5}}", "controller.reaching.k11: unknown key (allowed: k1, k2"),
        ("homing: {joints: [{method: absolute, speeed: 1}, {}, {}]}", "homing.joints[0].speeed: unknown key"),
        ("timing: {rt: {mlockal: true}}", "timing.rt.mlockal: unknown key (allowed: cpu_affinity"),
        ("sim: {faults: {silent: [{joint: 0, time: 1, count: 2}]}}", "sim.faults.silent[0].count: unknown"),
        (
            "telemetry: {live: {plotjugler: {}}}",
            "telemetry.live.plotjugler: unknown key (allowed: plotjuggler)",
        ),
    ],
)
def test_a_nested_typo_is_an_error_naming_the_key(tmp_path, fragment, named):
    f = tmp_path / "x.yaml"
    f.write_text(f"extends: sim\n{fragment}\n")
    with pytest.raises(ConfigError, match=re.escape(named)):
        load_config(f)
    assert named in schema.check_file(f)[0]["message"]


def test_request_arguments_are_checked_by_the_same_schema():
    with pytest.raises(IpcError, match=r"load: binary.colums: unknown key \(allowed: columns, rows\)"):
        validate({"cmd": "load", "args": {"name": "x", "binary": {"rows": 3, "colums": 4}}})
    with pytest.raises(IpcError, match=r"load: binary.columns: expected 4, 7 or 10, got 5"):
        validate({"cmd": "load", "args": {"name": "x", "binary": {"rows": 3, "columns": 5}}})
    with pytest.raises(IpcError, match=r"zero: pose: expected a number >= -12.5 <= 12.5, or null, got nan"):
        validate({"cmd": "zero", "args": {"joint": 1, "pose": float("nan")}})
    assert validate({"cmd": "zero", "args": {"joint": 1, "pose": 0.5}})[1] == {"joint": 1, "pose": 0.5}


def test_config_show_is_the_effective_config_and_reads_back_the_same(tmp_path):
    p = subprocess.run(
        [*NDOCTL, "config", "show", "--config", "sim", "--json"], capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr
    eff = json.loads(p.stdout)["result"]
    cfg = load_config("sim")
    assert eff["safety"]["torque_limit"] == list(cfg.safety.torque_limit)  # a default from the motors
    assert eff["homing"]["joints"][0]["torque"] == cfg.homing.joints[0].torque
    assert eff["controller"]["reaching"]["k2"] == list(cfg.controller.reaching.k2)
    assert "extends" not in eff and "fault_variants" not in eff["safety"]
    text = subprocess.run(
        [*NDOCTL, "config", "show", "sim"], capture_output=True, text=True, check=True
    ).stdout
    f = tmp_path / "shown.yaml"
    f.write_text(text)
    assert schema.check_file(f) == []
    assert schema.effective(f) == eff
    bad = subprocess.run(
        [*NDOCTL, "config", "show", str(tmp_path / "nope.yaml")], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "cannot read config file" in bad.stderr


def _numbers(node, path, key=None):
    """(path, the number's node, the Key that describes it) for every number in the schema."""
    from ndoarm.config.nodes import Either, Fixed, Joints, Many, Num, Opt
    from ndoarm.config.schema import Section

    if isinstance(node, Section):
        for name, (child, _) in node.fields.items():
            yield from _numbers(child, f"{path}.{name}" if path else name)
    elif isinstance(node, Opt | Joints | Many):  # an item's own Key has bounds, its container's the words
        yield from _numbers(
            getattr(node, "inner", None) or node.item, path, key if key and key.why else node.key
        )
    elif isinstance(node, Fixed | Either):
        for i, child in enumerate(getattr(node, "items", ()) or node.options):
            yield from _numbers(child, f"{path}[{i}]", key if key and key.why else node.key)
    elif isinstance(node, Num):
        yield path, node, key or node.key


def test_every_number_in_the_schema_has_a_description_and_a_bound():
    nums = list(_numbers(section_of(schema.ConfigFile), ""))
    assert len(nums) > 150
    undescribed = [p for p, _, k in nums if k is None or not k.why]
    unbounded = [
        p for p, n, _ in nums if n.key is None or (n.key.lo is None and n.key.hi is None and not n.key.inf)
    ]
    assert undescribed == [] and unbounded == []
