"""A hostile review of the config schema found these (each reproduced against the code before its fix):
odd YAML that escaped as something other than a ConfigError, values that slipped past a bound, and
`ndoctl config check` losing or misplacing errors. Each is a test here."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ndoarm import schema
from ndoarm.config import ConfigError, load_yaml, parse_yaml
from ndoarm.config.files import MAX_CONFIG_BYTES, positions
from ndoarm.daemon.calstore import calibration_path
from ndoarm.daemon.calstore import load as load_calibration
from ndoarm.daemon.config import load_config
from ndoarm.daemon.gains import gains_path, load_saved
from ndoarm.ipc import IpcError
from ndoarm.ipc.requests import validate

NDOCTL = [sys.executable, "-m", "ndoarm.cli"]


class Log:
    def __init__(self) -> None:
        self.events: list[tuple[str, dict]] = []

    def warning(self, event: str, **kw: object) -> None:
        self.events.append((event, kw))

    info = warning


def _file(tmp_path: Path, text: str, name: str = "x.yaml") -> Path:
    f = tmp_path / name
    f.write_text(text)
    return f


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("extends: sim\n? [a]\n: x\n", "a key must be a name"),
        ("extends: sim\ncontroller: {rate_hz: !!int 1.5}\n", "not valid YAML"),
        ("extends: sim\ncontroller: " + "{a: " * 300 + "1" + "}" * 300 + "\n", "x.yaml"),
        ("extends: sim\nsafety: {velocity_limit: &v [1, *v, 3]}\n", "safety.velocity_limit"),
    ],
    ids=["complex-key", "bad-tag", "deep", "self-alias"],
)
def test_odd_yaml_is_a_config_error_everywhere(tmp_path, text, named):
    f = _file(tmp_path, text)
    with pytest.raises(ConfigError, match=named):
        load_config(f)
    problems = schema.check_file(f)
    assert problems and named in problems[0]["message"]


def test_a_billion_laughs_is_walked_once_by_config_check(tmp_path):
    levels = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    levels += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 8)]
    text = "continuous_overrides:\n  " + "\n  ".join(levels) + "\n"
    where = positions(text, "bomb.yaml")
    assert len(where) < 200  # 10^8 paths if each alias were walked again
    assert schema.check_file(_file(tmp_path, "extends: sim\n" + text))  # and it answers


def test_yaml_is_read_as_yaml_1_2_core():
    d = parse_yaml("a: 010\nb: 0o17\nc: 0x1f\nd: 1e9\ne: yes\nf: on\ng: 1:30\nh: true\ni: .inf\n")
    assert d == {
        "a": 10,
        "b": 15,
        "c": 31,
        "d": 1e9,
        "e": "yes",
        "f": "on",
        "g": "1:30",
        "h": True,
        "i": float("inf"),
    }


def test_yes_is_not_true_and_merge_keys_work(tmp_path):
    with pytest.raises(ConfigError, match=r"sim\.embedded: expected true or false, got 'yes'"):
        load_config(_file(tmp_path, "extends: sim\nsim: {embedded: yes}\n"))
    text = "extends: sim\nstreaming:\n  <<: {holdover_s: 0.2, max_step: 0.04}\n  max_step: 0.03\n"
    c = load_config(_file(tmp_path, text))
    assert (c.streaming.holdover_s, c.streaming.max_step) == (0.2, 0.03)


def test_a_bare_name_never_comes_from_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "platform").write_text("arm: {link_masses: 1}\n")
    monkeypatch.chdir(tmp_path)
    assert load_config("sim").joints[0].can_id == 1  # the shipped platform's, not ./platform
    with pytest.raises(ConfigError, match=r"extends: 'nope': neither a file beside it nor a shipped config"):
        load_config(_file(tmp_path, "extends: nope\n"))


def test_the_torque_bounds_are_against_the_limit_that_acts(tmp_path):
    f = _file(tmp_path, "extends: sim\ncontroller: {torque_limit: .inf, reaching: {k2: 200}}\n")
    with pytest.raises(ConfigError, match=r"controller\.reaching\.k2: .* exceeds the torque limit 18 N m"):
        load_config(f)
    assert "exceeds the torque limit 18 N m" in schema.check_file(f)[0]["message"]
    empty = _file(tmp_path, "extends: sim\ncontroller:\n  # name: ctpd\n", "empty.yaml")
    assert load_config(empty).controller == load_config("sim").controller  # the base's section stands


def test_saved_gains_are_bounded_by_the_limit_that_acts(tmp_path):
    base = load_config("sim").controller
    p = gains_path(tmp_path, "can9")
    p.write_text("controller: {torque_limit: 1000, reaching: {k2: 50}}\n")
    log = Log()
    assert load_saved(p, base, log) is None
    assert any("exceeds the torque limit 18 N m" in str(kw.get("error")) for _, kw in log.events)


@pytest.mark.parametrize(
    ("body", "named"),
    [
        (json.dumps({"joints": [{"name": n, "offset": x} for n, x in (("a", 1e300), ("b", 0), ("c", 1))]}),
         "joints[0].offset: expected a number >= -12.5 <= 12.5"),
        ('{"joints": [], "joints": []}', "joints: given twice"),
    ],
)  # fmt: skip
def test_a_calibration_with_an_absurd_offset_or_a_key_twice_is_set_aside(tmp_path, body, named):
    p = calibration_path(tmp_path, "can9")
    p.write_text(body)
    log = Log()
    assert load_calibration(p, ["a", "b", "c"], log) is None
    assert any(named in str(kw.get("error")) for _, kw in log.events), log.events


def test_zero_takes_a_pose_and_a_joint_within_their_bounds():
    with pytest.raises(
        IpcError, match=r"zero: pose: expected a number >= -12.5 <= 12.5, or null, got 1e\+300"
    ):
        validate({"cmd": "zero", "args": {"joint": 0, "pose": 1e300}})
    with pytest.raises(IpcError, match=r"zero: joint: expected a joint index 0, 1 or 2, got 7"):
        validate({"cmd": "zero", "args": {"joint": 7}})


def test_config_check_reports_each_list_items_errors(tmp_path):
    text = (
        "extends: sim\nsim:\n  disturbances:\n    - {kind: bad, joint: 0, torque: 1}\n"
        "    - {kind: step, joint: 5, torque: 1}\n    - {kind: step, joint: 0, torque: 1.0e9}\n"
    )
    paths = [p["path"] for p in schema.check_file(_file(tmp_path, text))]
    assert paths == ["sim.disturbances[0].kind", "sim.disturbances[1].joint", "sim.disturbances[2].torque"]


def test_config_check_names_a_duplicate_id_not_a_missing_default(tmp_path):
    text = "extends: sim\njoints:\n" + "".join(
        f"  - {{name: j{i}, motor: ak80-9, can_id: 1, reply_id: 0}}\n" for i in range(3)
    )
    (p,) = schema.check_file(_file(tmp_path, text))
    assert p["path"] == "joints[0].can_id" and "used by more than one joint" in p["message"]


def test_a_single_number_is_named_and_located_where_it_is_given(tmp_path):
    f = _file(tmp_path, "extends: sim\ncontroller:\n  reaching: {k2: 1000}\n")
    (p,) = schema.check_file(f)
    assert (p["file"], p["line"], p["path"]) == (str(f), 3, "controller.reaching.k2")


def test_bounds_are_printed_as_enforced():
    with pytest.raises(
        ConfigError, match=r"sim\.q0\[1\]: expected a number >= -6\.28318530718 <= 6\.28318530718"
    ):
        from ndoarm.sim.config import parse_sim

        parse_sim({"q0": [0, 6.283186, 0]})


def test_show_writes_what_reads_back_and_a_null_section_is_its_default(tmp_path):
    f = _file(tmp_path, 'extends: sim\nbus: {channel: "1e3"}\nhoming:\n')
    eff = schema.effective(f)
    assert eff["bus"]["channel"] == "1e3" and eff["homing"]["joints"][0]["method"] == "absolute"
    text = subprocess.run(
        [*NDOCTL, "config", "show", str(f)], capture_output=True, text=True, check=True
    ).stdout
    back = _file(tmp_path, text, "back.yaml")
    assert schema.check_file(back) == [] and schema.effective(back) == eff


def test_a_config_file_over_its_size_bound_is_refused(tmp_path):
    f = tmp_path / "big.yaml"
    with f.open("w") as out:
        out.write("note: |\n")
        out.write(("  " + "x" * 98 + "\n") * (MAX_CONFIG_BYTES // 100 + 10))
    with pytest.raises(ConfigError, match=rf"larger than {MAX_CONFIG_BYTES} bytes"):
        load_yaml(f)
    assert os.path.getsize(f) > MAX_CONFIG_BYTES


def test_the_singular_arm_is_a_config_error(tmp_path):
    text = (
        "extends: sim\narm: {link_masses: [0.2, 1.0e-300, 1.0e-300],"
        " link_lengths: [0.08, 1.0e-300, 1.0e-300], yaw_inertia: 1.0e-4, rotor_inertia: 0}\n"
    )
    with pytest.raises(ConfigError):
        load_config(_file(tmp_path, text))


def test_a_key_name_cannot_pose_as_a_path():
    with pytest.raises(IpcError) as ei:
        validate({"cmd": "status", "args": {"x - at `$.safety": 1}})
    assert "unknown argument" in ei.value.message and json.dumps("x - at")[1:-1] in ei.value.message
