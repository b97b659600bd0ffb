"""The ``sim:`` and ``bus:`` sections of a config, for ndo-simarm. Errors name the key path."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ndoarm.config import ConfigError, as_number, check_keys, choice, flag, number, section, vec3
from ndoarm.control.model import Vec3

PACES = ("realtime", "lockstep")
DISTURBANCE_KINDS = ("step", "sine", "impulse")


@dataclass(frozen=True, slots=True)
class BusConfig:
    interface: str = "virtual"
    channel: str = "ndoarm"
    bitrate: float = 1_000_000.0
    fast_path: bool = True  # socketcan: the loop's frames straight on the socket (bus_fast.py)


@dataclass(frozen=True, slots=True)
class Disturbance:
    """External joint torque (N m, joint side): a step from ``time``, a sine, or a rectangular impulse
    of ``duration`` from ``time``."""

    kind: str
    joint: int
    torque: float = 0.0  # step / impulse height, sine amplitude
    time: float = 0.0
    duration: float = 0.0
    frequency_hz: float = 0.0
    phase: float = 0.0


@dataclass(frozen=True, slots=True)
class JointEvent:
    joint: int
    time: float
    count: int = 1  # drop bursts: replies dropped
    code: int = 0  # error: the code reported


@dataclass(frozen=True, slots=True)
class FaultConfig:
    drop_probability: Vec3 = (0.0, 0.0, 0.0)
    drop_bursts: tuple[JointEvent, ...] = ()
    reply_delay_s: float = 0.0
    silent: tuple[JointEvent, ...] = ()  # from time on the joint neither receives nor answers
    errors: tuple[JointEvent, ...] = ()  # from time on the joint reports code and produces no torque
    malformed: tuple[JointEvent, ...] = ()  # at time, one reply is replaced by a 3-byte frame
    power_cuts: tuple[tuple[float, float], ...] = ()  # (time, duration): every motor off, then a cold start


@dataclass(frozen=True, slots=True)
class SimConfig:
    pace: str = "lockstep"
    period_s: float = 1e-3
    plant_rate_hz: float = 10_000.0
    command_timeout_s: float = 0.05
    q0: Vec3 = (0.0, 0.0, 0.0)
    temperature: float = 30.0
    disturbances: tuple[Disturbance, ...] = ()
    faults: FaultConfig = FaultConfig()
    seed: int = 0
    # lockstep: after this long without any frame (wall clock), advance on our own (CHOSEN: 1 s, far
    # above a live host's cycle even in an emulated guest); None = never
    lockstep_idle_advance_s: float | None = 1.0
    # each motor's single-turn encoder after power-up: its reply is the true angle minus k * 2 pi / GR;
    # None = k = 0 (the true angle), "random" = k drawn from the seed in -3..3 (again after a power cut)
    power_up_turns: tuple[int, int, int] | str | None = None
    # mechanical stops (true joint angles, rad): stiff springs beyond them; None = none
    hard_stops: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None = None
    # frames on this extended id inject faults at once (sim/inject.py); None = ignored
    inject_id: int | None = None


def parse_bus(d: Any, path: str = "bus") -> BusConfig:
    d = section(d, path, required=False)
    check_keys(d, path, {"interface", "channel", "bitrate", "dbc", "fast_path"})
    iface = d.get("interface", "virtual")
    chan = d.get("channel", "ndoarm")
    if not isinstance(iface, str) or not iface:
        raise ConfigError(f"{path}.interface", f"expected a python-can interface name, got {iface!r}")
    if not isinstance(chan, str | int) or chan == "":
        raise ConfigError(f"{path}.channel", f"expected a channel name, got {chan!r}")
    fast = flag(d, "fast_path", path, True)
    rate = number(d, "bitrate", path, 1_000_000.0, lo=10_000.0, hi=1_000_000.0)
    return BusConfig(iface, str(chan), rate, fast)


def _joint(d: Any, path: str) -> int:
    j = d.get("joint")
    if isinstance(j, bool) or not isinstance(j, int) or not 0 <= j <= 2:
        raise ConfigError(f"{path}.joint", f"expected a joint index 0, 1 or 2, got {j!r}")
    return j


def _events(d: Any, path: str, with_count: bool = False, with_code: bool = False) -> tuple[JointEvent, ...]:
    if d is None:
        return ()
    if not isinstance(d, list):
        raise ConfigError(path, f"expected a list, got {d!r:.60}")
    out = []
    for i, e in enumerate(d):
        p = f"{path}[{i}]"
        e = section(e, p)
        check_keys(
            e,
            p,
            {"joint", "time"} | ({"count"} if with_count else set()) | ({"code"} if with_code else set()),
        )
        count = e.get("count", 1)
        if with_count and (isinstance(count, bool) or not isinstance(count, int) or count < 1):
            raise ConfigError(f"{p}.count", f"expected an integer >= 1, got {count!r}")
        code = e.get("code", 1)
        if with_code and (isinstance(code, bool) or not isinstance(code, int) or not 1 <= code <= 15):
            raise ConfigError(f"{p}.code", f"expected an error code 1..15, got {code!r}")
        out.append(JointEvent(_joint(e, p), number(e, "time", p, 0.0, lo=0.0), count, code))
    return tuple(out)


def parse_sim(d: Any, path: str = "sim") -> SimConfig:
    d = section(d, path, required=False)
    check_keys(
        d,
        path,
        {
            "pace",
            "period_s",
            "plant_rate_hz",
            "command_timeout_s",
            "q0",
            "temperature",
            "disturbances",
            "faults",
            "seed",
            "lockstep_idle_advance_s",
            "power_up_turns",
            "hard_stops",
            "inject_id",
            "embedded",  # read by ndod: run the simulated arm inside the daemon's process
        },
    )
    dist = []
    dl = d.get("disturbances") or []
    if not isinstance(dl, list):
        raise ConfigError(f"{path}.disturbances", f"expected a list, got {dl!r:.60}")
    for i, e in enumerate(dl):
        p = f"{path}.disturbances[{i}]"
        e = section(e, p)
        check_keys(e, p, {"kind", "joint", "torque", "time", "duration", "frequency_hz", "phase"})
        kind = choice(e, "kind", p, DISTURBANCE_KINDS, None)
        dist.append(
            Disturbance(
                kind,
                _joint(e, p),
                number(e, "torque", p),
                number(e, "time", p, 0.0, lo=0.0),
                number(e, "duration", p, 0.0 if kind != "impulse" else None, lo=0.0),
                number(e, "frequency_hz", p, 0.0 if kind != "sine" else None, lo=0.0),
                number(e, "phase", p, 0.0),
            )
        )
    fp = f"{path}.faults"
    f = section(d.get("faults"), fp, required=False)
    check_keys(
        f,
        fp,
        {"drop_probability", "drop_bursts", "reply_delay_s", "silent", "errors", "malformed", "power_cuts"},
    )
    cuts = []
    for i, c in enumerate(f.get("power_cuts") or []):
        cp = f"{fp}.power_cuts[{i}]"
        c = section(c, cp)
        check_keys(c, cp, {"time", "duration"})
        cuts.append((number(c, "time", cp, lo=0.0), number(c, "duration", cp, lo=0.0, lo_open=True)))
    faults = FaultConfig(
        drop_probability=vec3(f, "drop_probability", fp, (0.0, 0.0, 0.0), lo=0.0),
        drop_bursts=_events(f.get("drop_bursts"), f"{fp}.drop_bursts", with_count=True),
        reply_delay_s=number(f, "reply_delay_s", fp, 0.0, lo=0.0, hi=1.0),
        silent=_events(f.get("silent"), f"{fp}.silent"),
        errors=_events(f.get("errors"), f"{fp}.errors", with_code=True),
        malformed=_events(f.get("malformed"), f"{fp}.malformed"),
        power_cuts=tuple(cuts),
    )
    if any(p > 1.0 for p in faults.drop_probability):
        raise ConfigError(
            f"{fp}.drop_probability", f"expected probabilities <= 1, got {faults.drop_probability}"
        )
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ConfigError(f"{path}.seed", f"expected an integer, got {seed!r}")
    return SimConfig(
        power_up_turns=_turns(d.get("power_up_turns"), f"{path}.power_up_turns"),
        hard_stops=_stops(d.get("hard_stops"), f"{path}.hard_stops"),
        inject_id=_inject_id(d.get("inject_id"), f"{path}.inject_id"),
        pace=choice(d, "pace", path, PACES, "lockstep"),
        period_s=number(d, "period_s", path, 1e-3, lo=1e-5, hi=0.1),
        plant_rate_hz=number(d, "plant_rate_hz", path, 10_000.0, lo=10_000.0, hi=1e6),
        command_timeout_s=number(d, "command_timeout_s", path, 0.05, lo=0.0),
        q0=vec3(d, "q0", path, (0.0, 0.0, 0.0)),
        temperature=as_number(d.get("temperature", 30.0), f"{path}.temperature", lo=-40.0, hi=200.0),
        disturbances=tuple(dist),
        faults=faults,
        seed=seed,
        lockstep_idle_advance_s=None
        if d.get("lockstep_idle_advance_s", 1.0) is None
        else number(d, "lockstep_idle_advance_s", path, 1.0, lo=0.01),
    )


def _turns(v: Any, p: str) -> tuple[int, int, int] | str | None:
    if v is None or v == "random":
        return v
    ok = isinstance(v, list) and len(v) == 3
    if not ok or not all(isinstance(k, int) and not isinstance(k, bool) and -8 <= k <= 8 for k in v):
        raise ConfigError(
            p, f"expected 3 integers -8..8 (turns of the rotor encoder) or random, got {v!r:.60}"
        )
    return (v[0], v[1], v[2])


def _stops(v: Any, p: str) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]] | None:
    if v is None:
        return None
    if not isinstance(v, list) or len(v) != 3:
        raise ConfigError(p, f"expected 3 [min, max] pairs (null for none), got {v!r:.60}")
    out = []
    for i, pair in enumerate(v):
        if pair is None:
            out.append((-math.inf, math.inf))
            continue
        if not isinstance(pair, list) or len(pair) != 2:
            raise ConfigError(f"{p}[{i}]", f"expected [min, max] or null, got {pair!r}")
        lo, hi = (
            as_number(pair[0], f"{p}[{i}][0]", allow_inf=True),
            as_number(pair[1], f"{p}[{i}][1]", allow_inf=True),
        )
        if not lo < hi:
            raise ConfigError(f"{p}[{i}]", f"expected min < max, got [{lo:g}, {hi:g}]")
        out.append((lo, hi))
    return (out[0], out[1], out[2])


def _inject_id(v: Any, p: str) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or not 0x800 <= v <= 0x1FFFFFFF:
        raise ConfigError(p, f"expected an extended CAN id 0x800..0x1fffffff, got {v!r}")
    return v
