"""The whole config file's schema: one field per top-level section, each section's dataclass from the
module that owns it (the two ndod alone reads, ``telemetry`` and ``trajectories``: daemon/config.py). From it:
``check_file`` (every error of a file, with its line and column), ``effective`` (the config after
``extends:`` and the defaults), and the generated files (configs/schema.json, docs/config.md).

Defaults that come from another section (the safety's torque and temperature limits from the joints'
motors, a homing joint's torque from its torque limit) are filled into the data before it is checked,
by ndod's loader's ``with_defaults`` (daemon/config.py)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from ndoarm.config import ConfigError, Key, errors, load, load_yaml, resolve_config
from ndoarm.config.files import located
from ndoarm.config.schema import Opt, Section, plain, section_of
from ndoarm.control.gains import ControllerConfig
from ndoarm.control.params import ArmSection, ModelErrorSection
from ndoarm.daemon.config import TelemetryConfig, TrajectoriesConfig, load_config, with_defaults
from ndoarm.daemon.homing_config import HomingSection
from ndoarm.daemon.safety_config import SafetyConfig
from ndoarm.daemon.streaming import StreamingConfig
from ndoarm.daemon.timing import TimingConfig
from ndoarm.ipc.settings import IpcConfig
from ndoarm.motor.joints import JointEntry, JointMap, joints_of
from ndoarm.offline.scenario import ScenarioConfig, load_setup
from ndoarm.ros2.config import Ros2Config
from ndoarm.sim.config import BusConfig, SimConfig
from ndoarm.telemetry.foxglove import FoxgloveConfig

Joints3 = tuple[JointEntry, JointEntry, JointEntry]


@dataclass(frozen=True, slots=True)
class ConfigFile:
    """A config file after ``extends:``: every section optional here; ndod needs arm and joints, the
    offline simulator arm, joints and scenario (their loaders say so)."""

    arm: Annotated[ArmSection | None, Key("the arm's true parameters (the plant; the model is hbar x)")] = (
        None
    )
    model_error: Annotated[ModelErrorSection | None, Key("the controller's model error")] = None
    controller: Annotated[ControllerConfig | None, Key("the control law, its gains and observer")] = None
    continuous_overrides: Annotated[
        dict[str, Any] | None,
        Key("controller keys applied over controller in the offline continuous mode (the paper's Table 2)"),
    ] = None
    scenario: Annotated[ScenarioConfig | None, Key("the offline simulator's run")] = None
    joints: Annotated[
        Joints3 | None, Key("the joints: motor, ids, gear, direction", expect="a list of 3 joints")
    ] = None
    bus: Annotated[BusConfig | None, Key("the CAN bus")] = None
    sim: Annotated[SimConfig | None, Key("the simulated arm (ndo-simarm, or embedded in ndod)")] = None
    timing: Annotated[TimingConfig | None, Key("the loop's pacing and real-time set-up")] = None
    safety: Annotated[SafetyConfig | None, Key("limits, watchdogs and the motion envelope")] = None
    telemetry: Annotated[TelemetryConfig | None, Key("the telemetry ring and the live streams")] = None
    trajectories: Annotated[TrajectoriesConfig | None, Key("trajectories loaded into ndod")] = None
    ipc: Annotated[IpcConfig | None, Key("the control socket")] = None
    homing: Annotated[HomingSection | None, Key("how each joint's absolute angle is found")] = None
    streaming: Annotated[StreamingConfig | None, Key("streaming setpoints")] = None
    ros2: Annotated[Ros2Config | None, Key("ndod on ROS 2 (DDS): topics, services; null: off")] = None
    foxglove: Annotated[FoxgloveConfig | None, Key("the arm live in Foxglove (WebSocket); null: off")] = None
    note: Annotated[str | None, Key("free text")] = None


def _joints(raw: dict[str, Any]) -> tuple[JointMap, ...] | None:
    return _joints_or_error(raw)[0]


def _joints_or_error(raw: dict[str, Any]) -> tuple[tuple[JointMap, ...] | None, ConfigError | None]:
    """The joints (the other sections' defaults come from their motors), or why there are none."""
    j = raw.get("joints")
    if not isinstance(j, list) or len(j) != 3:
        return None, None  # the schema says what is wrong with the list
    try:
        entries = tuple(load(JointEntry, e, f"joints[{i}]") for i, e in enumerate(j))
        return joints_of(entries), None  # type: ignore[arg-type]
    except ConfigError as exc:
        return None, exc


def check_file(name_or_path: str | Path) -> list[dict[str, Any]]:
    """Every error of a config file: the schema's (all of them: types, bounds, unknown keys at any
    depth), then, when there are none, the checks across sections its loaders make (ndod's: bus load,
    torque bounds against the safety's limit, homing; the offline simulator's). Each as {file, line,
    column, path, message}; line and column where the YAML gives them, in the file that set the key."""
    try:
        path = resolve_config(str(name_or_path))
        raw = load_yaml(path)
    except ConfigError as exc:
        file = exc.path.split(": ")[0] if exc.line is not None else str(name_or_path)
        return [{"file": file, "line": exc.line, "column": exc.column, "path": exc.path, "message": str(exc)}]
    where = located(path)
    joints, bad = _joints_or_error(raw)
    found, cfg = errors(ConfigFile, with_defaults(raw, joints))
    if bad is not None:  # a check across joints (ids): the defaults from their motors wait for it
        found = [e for e in found if "could not be worked out" not in str(e)]
        if not any(e.path.startswith("joints") for e in found):
            found.append(bad)
    if not found and cfg is not None:
        found = _semantic(path, raw, cfg)
    out = [_problem(e, where, path) for e in found]
    return sorted(out, key=lambda p: (p["file"] != str(path), p["file"], p["line"] or 0, p["column"] or 0))


# a file with one of these (after extends) configures a daemon; without, it is a parameter set (platform,
# paper-sim) that the offline simulator runs and a daemon's config extends
DAEMON_SECTIONS = frozenset(("bus", "sim", "timing", "safety", "ipc", "homing", "streaming", "telemetry"))


def _semantic(path: Path, raw: dict[str, Any], cfg: ConfigFile) -> list[ConfigError]:
    """The first error of the checks across sections: ndod's loader's (a daemon's config), then the
    offline simulator's (a file with a scenario)."""
    try:
        if cfg.arm is not None and cfg.joints is not None and DAEMON_SECTIONS & set(raw):
            load_config(path)
        if cfg.scenario is not None:
            for mode in ("sampled", "continuous"):
                load_setup(str(path), mode)
    except ConfigError as exc:
        return [exc]
    return []


def _tokens(p: str) -> tuple[str | int, ...]:
    import re

    return tuple(int(i) if i else k for k, i in re.findall(r"([^.\[\]]+)|\[(\d+)\]", p))


def _problem(e: ConfigError, where: dict, path: Path) -> dict[str, Any]:
    tokens = _tokens(e.path)
    while tokens and tokens not in where:
        tokens = tokens[:-1]
    file, line, col = where.get(tokens, (str(path), None, None))
    return {"file": file, "line": line, "column": col, "path": e.path, "message": str(e)}


def as_data(node: Any, v: Any) -> Any:
    """A built value as the config file writes it (only the schema's keys; lists; inf as the word)."""
    if isinstance(node, Opt):
        return None if v is None else as_data(node.inner, v)
    if isinstance(node, Section):
        return {k: as_data(n, getattr(v, k)) for k, (n, _) in node.fields.items()}
    if isinstance(v, tuple | list):
        child = getattr(node, "item", None)
        items = getattr(node, "items", None)
        return [as_data(items[i] if items else child, x) for i, x in enumerate(v)]
    return plain(v)


# the sections ndod uses with their defaults when a file leaves them out (``show`` shows them so)
DEFAULTED = ("model_error", "controller", "bus", "timing", "safety", "telemetry", "trajectories", "ipc")


def effective(name_or_path: str | Path) -> dict[str, Any]:
    """The config after ``extends:`` and every default, as data (ConfigError on the first error): the
    sections ndod reads with their defaults where the file has none (homing, streaming too when it
    has joints), the rest as given."""
    raw = load_yaml(resolve_config(str(name_or_path)))
    joints = _joints(raw)
    for name in (*DEFAULTED, "homing", "streaming") if joints is not None else ():
        if raw.get(name) is None:
            raw[name] = {}
    if joints is not None and isinstance(raw["homing"], dict) and raw["homing"].get("joints") is None:
        raw["homing"] = {**raw["homing"], "joints": [{}, {}, {}]}
    cfg = load(ConfigFile, with_defaults(raw, joints))
    data = as_data(section_of(ConfigFile), cfg)
    return {k: v for k, v in data.items() if v is not None}


# --- the generated files -------------------------------------------------------------------------------

SCHEMA_FILE = "schema.json"
EDITOR_LINE = f"# yaml-language-server: $schema={SCHEMA_FILE}"

SECTION_TEXT = {
    "arm": "The true plant's parameters; the controller's model is `model_error.hbar` times them (eq. 2).",
    "controller": "The law, its gains and the observer (each gain's bound: controller.md, *Gain"
    " bounds*; one that scales with the loop's rate is checked at `rate_hz`).",
    "safety": "The defaults of `torque_limit` and the temperatures are the joints' motors' (motor/table.py).",
    "homing": "A joint's `torque` defaults to min(2 N m, its torque limit).",
}


def generated(schema_dir: Path, docs: Path) -> dict[Path, str]:
    """The files the schema writes: schema.json (in ``schema_dir`` and the package's data) and the
    reference (``docs``)."""
    from ndoarm.config.document import json_text, reference

    text = json_text(ConfigFile, "ndoarm config file")
    head = (
        "# Configuration reference\n\n"
        "Generated from the schema (`ndoctl config schema --write`; CI checks it is current):\n"
        "every key of a config file, its type, unit, bound and default. A per-joint triple takes one\n"
        "number for all three. Check a file with `ndoctl config check FILE`; see the effective config\n"
        f"with `ndoctl config show`. Editors check a config against `configs/{SCHEMA_FILE}` as it is\n"
        f"typed (the shipped configs' first line: `{EDITOR_LINE}`).\n\n"
        "`extends: NAME_OR_PATH` loads that config first and merges this file over it, key by key: a path\n"
        "(`FILE.yaml`, or with a directory) is relative to the file that says it, a bare name is a shipped\n"
        "config (never a file in the working directory). An empty section (`controller:` with every key\n"
        "commented out) keeps the extended file's. YAML is read as YAML 1.2's core schema: `yes` and `on`\n"
        "are words, `010` is ten, `1e9` a number.\n\n"
    )
    out = {schema_dir / SCHEMA_FILE: text, docs: head + reference(ConfigFile, SECTION_TEXT)}
    data = Path(__file__).parent / "data" / SCHEMA_FILE
    out[data] = text
    return out
