"""Runtime gains (``ndoctl gains show | set KEY=VALUE ... [--save]``): a change to the ``controller``
section validated as at load (the section's own checks and every key's bound, control/bounds.py; the
torque limit within the safety's and the torque bounds against it; the observer's eigenvalues reported
against the rate), the diff for the log, and the overrides file in the
state directory (``gains-<channel>.yaml``) that ``--save`` writes and ndod reads at start. Pure but for
``save`` / ``load_saved``. The loop applies a change only where it is safe (daemon/requests.py)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

from ndoarm.config import ConfigError, Key, deep_merge, flatten, load, parse_yaml
from ndoarm.control.bounds import check_torque
from ndoarm.control.gains import ControllerConfig, parse_controller
from ndoarm.control.model import ArmParams
from ndoarm.daemon.statefile import read as read_state_file
from ndoarm.daemon.statefile import set_aside

NOT_RUNTIME = ("name", "rate_hz")  # a law or a rate is a restart, not a gain
# the plant's compensations of issue 26 (8o, 8p, 8q, the ripple's start) change what the law is given or
# what it sends, not a gain: a change of them while running would step the torque; set them by config
RESTART_ONLY = ("notch", "backlash", "payload", "ripple_ff.start_sin", "ripple_ff.start_cos")


def as_section(c: ControllerConfig) -> dict[str, Any]:
    """The controller section as the config file writes it (lists, not tuples; no hbar)."""

    def plain(x: Any) -> Any:
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, list | tuple):
            return [plain(v) for v in x]
        return x

    d = plain(dataclasses.asdict(c))
    d.pop("hbar", None)
    return d


def change(
    current: ControllerConfig,
    changes: dict[str, Any],
    safety_torque: tuple[float, float, float],
    nominal: ArmParams,
) -> tuple[ControllerConfig, dict[str, tuple[Any, Any]], dict[str, float]]:
    """(the new config, {key: (old, new)}, the observer's eigenvalues against the rate); ConfigError
    naming the key otherwise. ``changes``: {"reaching.k2": [0.6, 0.6, 0.3], "observer.gain": 1.2, ...}
    (values already parsed, e.g. by YAML)."""
    sec = as_section(current)
    known = flatten(sec)
    for key, value in changes.items():
        if key in NOT_RUNTIME or key in RESTART_ONLY or key.split(".")[0] in RESTART_ONLY:
            raise ConfigError(f"controller.{key}", "not a runtime gain: change the config and restart ndod")
        if key not in known:
            near = ", ".join(k for k in known if k.split(".")[0] == key.split(".")[0]) or ", ".join(known)
            raise ConfigError(f"controller.{key}", f"no such gain (known: {near})")
        node = sec
        *parents, leaf = key.split(".")
        for p in parents:
            node = node[p]
        node[leaf] = value
    new = parse_controller(sec, hbar=current.hbar)
    for i, (t, lim) in enumerate(zip(new.torque_limit, safety_torque, strict=True)):
        if t > lim:
            raise ConfigError(
                f"controller.torque_limit[{i}]", f"{t:g} N m exceeds the safety limit {lim:g} N m"
            )
    eff = tuple(min(a, b) for a, b in zip(new.torque_limit, safety_torque, strict=True))
    check_torque(new, (eff[0], eff[1], eff[2]))  # control/bounds.py, against the limit that will act
    new_f = flatten(as_section(new))
    diff = {k: (known[k], new_f[k]) for k in new_f if new_f[k] != known[k]}
    ev: dict[str, float] = {}
    if "observer.gain" in diff or "observer.structure" in diff:
        from ndoarm.control.observer import eigenvalue_range  # numpy: the service process only

        lo, hi, _ = eigenvalue_range(nominal, new.observer.gain, new.observer.structure, n=100)
        if not lo > 0.0:
            raise ConfigError(
                "controller.observer.gain", f"the observer's eigenvalues reach {lo:g} 1/s: unstable"
            )
        ev = {"min_per_s": lo, "max_per_s": hi, "max_lambda_T": hi * new.period}
    return new, diff, ev


@dataclass(frozen=True, slots=True)
class GainsFile:
    """``gains-<channel>.yaml``: the controller keys ``--save`` wrote, over the config's section."""

    controller: Annotated[dict[str, Any], Key("controller keys, as in the config's section")]


def gains_path(state_dir: Path, channel: str) -> Path:
    return state_dir / f"gains-{channel}.yaml"


def save(path: Path, c: ControllerConfig) -> None:
    import yaml

    body = {k: v for k, v in as_section(c).items() if k not in NOT_RUNTIME}
    if all(math.isinf(x) for x in body["torque_limit"]):
        body.pop("torque_limit")
    tmp = path.with_suffix(".tmp")
    tmp.write_text(
        "# written by `ndoctl gains set ... --save`; ndod applies it over its config's controller section\n"
        + yaml.safe_dump({"controller": body}, sort_keys=True)
    )
    tmp.replace(path)


def load_saved(path: Path, base: ControllerConfig, log: Any) -> ControllerConfig | None:
    """The saved gains over ``base``, or None: no file, or a bad one (daemon/statefile.py: not a regular
    file in the state directory, too large or too deep; not YAML; a key or value the ``controller``
    section refuses, its bounds included), which is logged naming the file and the key and set aside as
    ``<name>.bad-<UTC date-time>``: ndod starts with its config's gains."""
    import yaml

    try:
        text = read_state_file(path, path.parent)
        if text is None:
            return None
        saved = load(GainsFile, parse_yaml(text) or {}, path.name)
        over = {k: v for k, v in saved.controller.items() if k not in NOT_RUNTIME}
        where = f"{path.name}: controller"
        new = parse_controller(deep_merge(as_section(base), over), where, hbar=base.hbar)
        lim = tuple(min(a, b) for a, b in zip(new.torque_limit, base.torque_limit, strict=True))
        check_torque(new, (lim[0], lim[1], lim[2]), where)  # against the limit that will act
        return new
    except (ValueError, yaml.YAMLError, RecursionError) as exc:  # ConfigError, StateFileError: ValueErrors
        set_aside(path, log, "gains_set_aside", f"{type(exc).__name__}: {exc}")
        return None
