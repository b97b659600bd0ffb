"""YAML configuration to frozen dataclasses. Every error names the key path, the bad value and what was
expected, e.g. ``controller.reaching.k2[1]: expected a number >= 0, got 'abc'``.

Sections: ``arm`` (the true plant, model.ArmParams), ``model_error`` (hbar), ``controller`` (law, gains,
observer), ``scenario`` (offline simulator). Later sections (joints, bus, safety) are parsed by their own
modules with the same helpers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from ndoarm.model import ArmParams, Vec3


class ConfigError(ValueError):
    """A configuration value is missing or wrong. The message starts with the key path."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(f"{path}: {message}")
        self.path = path


# --- generic helpers ------------------------------------------------------------------------------


def deep_merge(base: Any, over: Any) -> Any:
    """``over`` on top of ``base``: mappings merge key by key, anything else replaces."""
    if not isinstance(base, dict) or not isinstance(over, dict):
        return over
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(base[k], v) if k in base else v
    return out


def load_yaml(path: str | Path, _depth: int = 0) -> dict[str, Any]:
    """A YAML config as a dict. ``extends: NAME_OR_PATH`` (a shipped config name, or a path relative to
    this file) loads that config first and merges this one on top of it."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(str(p), f"cannot read config file ({exc.strerror})") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(str(p), f"not valid YAML: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(str(p), f"expected a mapping at the top level, got {type(data).__name__}")
    base = data.pop("extends", None)
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(f"{p}: extends", f"expected a config name or path, got {base!r}")
        if _depth > 4:
            raise ConfigError(f"{p}: extends", "more than 5 levels of extends (a cycle?)")
        rel = p.parent / base
        target = rel if rel.suffix in (".yaml", ".yml") and rel.exists() else resolve_config(base)
        data = deep_merge(load_yaml(target, _depth + 1), data)
    return data


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped inside the package (``ndoarm/data/NAME.yaml``)."""
    ref = resources.files("ndoarm").joinpath("data", f"{name}.yaml")
    return Path(str(ref))


def resolve_config(name_or_path: str) -> Path:
    """A path to an existing YAML file, or the name of a shipped config (paper-sim, platform)."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    b = builtin_config_path(name_or_path)
    if not b.exists():
        raise ConfigError(name_or_path, "neither a config file nor a shipped config name")
    return b


def section(d: Any, path: str, *, required: bool = True) -> Mapping[str, Any]:
    if d is None and not required:
        return {}
    if not isinstance(d, Mapping):
        raise ConfigError(path, f"expected a mapping, got {_show(d)}")
    return d


def check_keys(d: Mapping[str, Any], path: str, allowed: set[str]) -> None:
    unknown = sorted(set(d) - allowed)
    if unknown:
        raise ConfigError(f"{path}.{unknown[0]}", f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _show(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def number(
    d: Mapping[str, Any],
    key: str,
    path: str,
    default: float | None = None,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    allow_inf: bool = False,
) -> float:
    p = f"{path}.{key}"
    if key not in d or d[key] is None:
        if default is None:
            raise ConfigError(p, "missing (expected a number)")
        return default
    return as_number(d[key], p, lo=lo, hi=hi, lo_open=lo_open, allow_inf=allow_inf)


def as_number(
    v: Any,
    p: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    allow_inf: bool = False,
) -> float:
    want = "a number"
    if lo is not None:
        want += f" {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        want += f" <= {hi:g}"
    if isinstance(v, str) and allow_inf and v.strip().lower() in ("inf", ".inf", "infinity"):
        v = math.inf
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ConfigError(p, f"expected {want}, got {_show(v)}")
    x = float(v)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise ConfigError(p, f"expected {want}, got {_show(v)}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ConfigError(p, f"expected {want}, got {_show(v)}")
    if hi is not None and x > hi:
        raise ConfigError(p, f"expected {want}, got {_show(v)}")
    return x


def vec3(
    d: Mapping[str, Any],
    key: str,
    path: str,
    default: Vec3 | None = None,
    *,
    lo: float | None = None,
    lo_open: bool = False,
    allow_inf: bool = False,
) -> Vec3:
    """Three numbers; a single number is broadcast to all three joints."""
    p = f"{path}.{key}"
    if key not in d or d[key] is None:
        if default is None:
            raise ConfigError(p, "missing (expected 3 numbers, one per joint)")
        return default
    v = d[key]
    if isinstance(v, int | float | str) and not isinstance(v, bool):
        x = as_number(v, p, lo=lo, lo_open=lo_open, allow_inf=allow_inf)
        return (x, x, x)
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise ConfigError(p, f"expected 3 numbers (one per joint) or one number, got {_show(v)}")
    a, b, c = (
        as_number(x, f"{p}[{i}]", lo=lo, lo_open=lo_open, allow_inf=allow_inf) for i, x in enumerate(v)
    )
    return (a, b, c)


def choice(d: Mapping[str, Any], key: str, path: str, options: tuple[str, ...], default: str | None) -> str:
    p = f"{path}.{key}"
    v = d.get(key, default)
    if v is None:
        raise ConfigError(p, f"missing (expected one of {', '.join(options)})")
    if v not in options:
        raise ConfigError(p, f"expected one of {', '.join(options)}, got {_show(v)}")
    return str(v)


# --- arm --------------------------------------------------------------------------------------------


def parse_arm(d: Any, path: str = "arm") -> ArmParams:
    d = section(d, path)
    check_keys(
        d,
        path,
        {
            "link_masses",
            "link_lengths",
            "yaw_inertia",
            "gravity",
            "rotor_inertia",
            "friction",
            "payload_mass",
            "note",
        },
    )
    fr = section(d.get("friction"), f"{path}.friction", required=False)
    check_keys(fr, f"{path}.friction", {"viscous", "coulomb"})
    try:
        return ArmParams(
            link_masses=vec3(d, "link_masses", path, lo=0.0),
            link_lengths=vec3(d, "link_lengths", path, lo=0.0),
            yaw_inertia=number(d, "yaw_inertia", path, lo=0.0),
            gravity=number(d, "gravity", path, 9.8),
            rotor_inertia=vec3(d, "rotor_inertia", path, (0.0, 0.0, 0.0), lo=0.0),
            viscous=vec3(fr, "viscous", f"{path}.friction", (0.0, 0.0, 0.0), lo=0.0),
            coulomb=vec3(fr, "coulomb", f"{path}.friction", (0.0, 0.0, 0.0), lo=0.0),
            payload_mass=number(d, "payload_mass", path, 0.0, lo=0.0),
        )
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(path, str(exc)) from exc


# --- controller ---------------------------------------------------------------------------------------

CONTROLLER_NAMES = ("ndo-bgftsmc", "bgftsmc", "ndo-lsmc", "ndo-nftsmc", "ctpd")
OBSERVER_STRUCTURES = ("lower-triangular", "diagonal")


@dataclass(frozen=True, slots=True)
class ObserverConfig:
    gain: float = 456.0  # FOUND (paper text): p = 456 L qd
    structure: str = "lower-triangular"  # FOUND: unit lower-triangular L; "diagonal" is the CHOSEN option
    # CHOSEN: samples between a torque command and the feedback that first shows its effect; 1 for
    # MIT-mode motors, which reply to each command with the state at its arrival.
    feedback_delay: int = 1


@dataclass(frozen=True, slots=True)
class GftsmConfig:  # eq. 21; all CHOSEN (controller.md 2.6)
    alpha: Vec3 = (7.0, 7.0, 7.0)
    beta: Vec3 = (2.0, 2.0, 2.0)
    p: float = 9.0
    o: float = 5.0
    eps: float = 1e-3  # decision 3: floor on |e| in |e|^(o/p - 1)


@dataclass(frozen=True, slots=True)
class ReachingConfig:  # eqs. 26-27, 29; all CHOSEN
    mu1: float = 0.5
    mu2: float = 0.5
    k1: Vec3 = (30.0, 30.0, 30.0)
    k2: Vec3 = (80.0, 60.0, 40.0)
    z: float = 0.5


@dataclass(frozen=True, slots=True)
class ImpfalConfig:  # eq. 28; all CHOSEN
    b: float = 0.5
    c: float = 0.02
    d: float = 1.0
    f1: float = 1.0
    f2: float = 1.0


@dataclass(frozen=True, slots=True)
class LsmcConfig:  # controller.md 2.4; L FOUND
    lam: Vec3 = (5.0, 5.0, 5.0)


@dataclass(frozen=True, slots=True)
class NftsmcConfig:  # controller.md 2.4; FOUND values, CHOSEN coefficient convention
    alpha: float = 7.0
    beta: float = 2.0
    gamma: float = 2.0
    p: float = 9.0
    q: float = 5.0  # |e_dot|^(2 - p/q) has a positive exponent: no singular term to floor


@dataclass(frozen=True, slots=True)
class CtpdConfig:  # CHOSEN baseline: critically damped at 20 rad/s
    kp: Vec3 = (400.0, 400.0, 400.0)
    kd: Vec3 = (40.0, 40.0, 40.0)


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    name: str = "ndo-bgftsmc"
    rate_hz: float = 1000.0
    hbar: float = 0.98  # FOUND: M0 = hbar M
    torque_limit: Vec3 = (math.inf, math.inf, math.inf)  # the controller's own saturation (N*m)
    observer: ObserverConfig = field(default_factory=ObserverConfig)
    gftsm: GftsmConfig = field(default_factory=GftsmConfig)
    reaching: ReachingConfig = field(default_factory=ReachingConfig)
    impfal: ImpfalConfig = field(default_factory=ImpfalConfig)
    lsmc: LsmcConfig = field(default_factory=LsmcConfig)
    nftsmc: NftsmcConfig = field(default_factory=NftsmcConfig)
    ctpd: CtpdConfig = field(default_factory=CtpdConfig)

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz


def parse_controller(d: Any, path: str = "controller", hbar: float = 0.98) -> ControllerConfig:
    d = section(d, path, required=False)
    check_keys(
        d,
        path,
        {
            "name",
            "rate_hz",
            "torque_limit",
            "observer",
            "gftsm",
            "reaching",
            "impfal",
            "lsmc",
            "nftsmc",
            "ctpd",
        },
    )
    df = ControllerConfig()

    ob = section(d.get("observer"), f"{path}.observer", required=False)
    check_keys(ob, f"{path}.observer", {"gain", "structure", "feedback_delay"})
    fd = ob.get("feedback_delay", df.observer.feedback_delay)
    if fd not in (0, 1) or isinstance(fd, bool):
        raise ConfigError(f"{path}.observer.feedback_delay", f"expected 0 or 1 (samples), got {fd!r}")
    observer = ObserverConfig(
        gain=number(ob, "gain", f"{path}.observer", df.observer.gain, lo=0.0, lo_open=True),
        structure=choice(ob, "structure", f"{path}.observer", OBSERVER_STRUCTURES, df.observer.structure),
        feedback_delay=int(fd),
    )

    pg = f"{path}.gftsm"
    g = section(d.get("gftsm"), pg, required=False)
    check_keys(g, pg, {"alpha", "beta", "p", "o", "eps"})
    gftsm = GftsmConfig(
        alpha=vec3(g, "alpha", pg, df.gftsm.alpha, lo=0.0, lo_open=True),
        beta=vec3(g, "beta", pg, df.gftsm.beta, lo=0.0),
        p=number(g, "p", pg, df.gftsm.p, lo=0.0, lo_open=True),
        o=number(g, "o", pg, df.gftsm.o, lo=0.0, lo_open=True),
        eps=number(g, "eps", pg, df.gftsm.eps, lo=0.0, lo_open=True),
    )
    if not gftsm.p > gftsm.o:
        raise ConfigError(f"{pg}.o", f"expected o < p (p/o > 1, eq. 21), got o={gftsm.o:g}, p={gftsm.p:g}")

    pr = f"{path}.reaching"
    r = section(d.get("reaching"), pr, required=False)
    check_keys(r, pr, {"mu1", "mu2", "k1", "k2", "z"})
    reaching = ReachingConfig(
        mu1=number(r, "mu1", pr, df.reaching.mu1, lo=0.0),
        mu2=number(r, "mu2", pr, df.reaching.mu2, lo=0.0),
        k1=vec3(r, "k1", pr, df.reaching.k1, lo=0.0),
        k2=vec3(r, "k2", pr, df.reaching.k2, lo=0.0),
        z=number(r, "z", pr, df.reaching.z, lo=0.0, lo_open=True, hi=1.0),
    )

    pi = f"{path}.impfal"
    im = section(d.get("impfal"), pi, required=False)
    check_keys(im, pi, {"b", "c", "d", "f1", "f2"})
    impfal = ImpfalConfig(
        b=number(im, "b", pi, df.impfal.b, lo=0.0, lo_open=True, hi=1.0),
        c=number(im, "c", pi, df.impfal.c, lo=0.0, lo_open=True),
        d=number(im, "d", pi, df.impfal.d, lo=0.0, lo_open=True),
        f1=number(im, "f1", pi, df.impfal.f1, lo=0.0, lo_open=True),
        f2=number(im, "f2", pi, df.impfal.f2, lo=0.0),
    )
    if not impfal.d > impfal.c:
        raise ConfigError(f"{pi}.d", f"expected d > c (eq. 28 zones), got c={impfal.c:g}, d={impfal.d:g}")

    pl = f"{path}.lsmc"
    ls = section(d.get("lsmc"), pl, required=False)
    check_keys(ls, pl, {"lam"})
    lsmc = LsmcConfig(lam=vec3(ls, "lam", pl, df.lsmc.lam, lo=0.0, lo_open=True))

    pn = f"{path}.nftsmc"
    nf = section(d.get("nftsmc"), pn, required=False)
    check_keys(nf, pn, {"alpha", "beta", "gamma", "p", "q"})
    nftsmc = NftsmcConfig(
        alpha=number(nf, "alpha", pn, df.nftsmc.alpha, lo=0.0, lo_open=True),
        beta=number(nf, "beta", pn, df.nftsmc.beta, lo=0.0, lo_open=True),
        gamma=number(nf, "gamma", pn, df.nftsmc.gamma, lo=1.0),
        p=number(nf, "p", pn, df.nftsmc.p, lo=0.0, lo_open=True),
        q=number(nf, "q", pn, df.nftsmc.q, lo=0.0, lo_open=True),
    )
    ratio = nftsmc.p / nftsmc.q
    if not 1.0 < ratio < 2.0:
        raise ConfigError(f"{pn}.p", f"expected 1 < p/q < 2 (NFTSM), got p/q = {ratio:g}")
    if not nftsmc.gamma > ratio:
        raise ConfigError(f"{pn}.gamma", f"expected gamma > p/q = {ratio:g}, got {nftsmc.gamma:g}")

    pc = f"{path}.ctpd"
    ct = section(d.get("ctpd"), pc, required=False)
    check_keys(ct, pc, {"kp", "kd"})
    ctpd = CtpdConfig(kp=vec3(ct, "kp", pc, df.ctpd.kp, lo=0.0), kd=vec3(ct, "kd", pc, df.ctpd.kd, lo=0.0))

    return ControllerConfig(
        name=choice(d, "name", path, CONTROLLER_NAMES, df.name),
        rate_hz=number(d, "rate_hz", path, df.rate_hz, lo=1.0, hi=20000.0),
        hbar=hbar,
        torque_limit=vec3(d, "torque_limit", path, df.torque_limit, lo=0.0, lo_open=True, allow_inf=True),
        observer=observer,
        gftsm=gftsm,
        reaching=reaching,
        impfal=impfal,
        lsmc=lsmc,
        nftsmc=nftsmc,
        ctpd=ctpd,
    )


def parse_hbar(d: Any, path: str = "model_error") -> float:
    d = section(d, path, required=False)
    check_keys(d, path, {"hbar", "note"})
    return number(d, "hbar", path, 0.98, lo=0.0, lo_open=True, hi=2.0)
