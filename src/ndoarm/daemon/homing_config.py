"""The ``homing:`` section: how each joint's absolute angle is established after a motor power-up
(docs/safety.md, "Homing"), and the ambiguity period a single-turn rotor encoder leaves. Pure.

A geared joint whose motor has a single-turn rotor encoder knows its output angle only modulo
2 pi / (GR_motor * GR_joint) after power-up (an AK80-9 at 9:1: 40 deg), and MIT-mode firmware keeps
no zero. Methods:
- ``absolute``: an output-side encoder; the reply is trusted (homed at the first reply);
- ``band``: the joint cannot leave ``band`` (narrower than one period): the unique candidate angle in
  it is taken, refused when there is none or more than one;
- ``stop``: a guided move at ``speed`` with at most ``torque`` towards a mechanical stop at ``angle``,
  detected by stall (|qd| < stall_velocity with the torque at its cap for stall_time_s);
- ``manual``: ``ndoctl zero`` with the arm held at a known pose (``pose``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ndoarm.config import ConfigError, as_number, check_keys, choice, number, section
from ndoarm.motor.joints import JointMap

METHODS = ("absolute", "band", "stop", "manual")


@dataclass(frozen=True, slots=True)
class JointHoming:
    method: str = "absolute"
    band: tuple[float, float] = (-math.inf, math.inf)  # band: the joint's travel, rad
    direction: float = -1.0  # stop: the direction of the guided move (+1 / -1)
    angle: float = 0.0  # stop: the joint angle at the stop, rad; manual: the default pose
    speed: float = 0.2  # stop: rad/s of the guided move (CHOSEN: slow enough to stop on a stall)
    torque: float = 2.0  # stop: N m cap while seeking (CHOSEN: above friction + gravity, below harm)
    max_travel: float = 1.5  # stop: rad moved without a stall -> homing fails (CHOSEN)
    backoff: float = 0.05  # stop: rad moved back off the stop once found (CHOSEN)


@dataclass(frozen=True, slots=True)
class HomingConfig:
    joints: tuple[JointHoming, JointHoming, JointHoming] = (JointHoming(), JointHoming(), JointHoming())
    # a joint silent this many cycles in a row may have lost power: unhomed (CHOSEN: 50 ms at 1 kHz,
    # far beyond a dropped reply, well below a motor's boot time)
    power_cycle_gap_cycles: int = 50
    stall_velocity: float = 0.02  # rad/s (CHOSEN: ~1 velocity LSB of an AK80-9 reply at the joint)
    stall_time_s: float = 0.05  # CHOSEN
    lead: float = 0.05  # rad: the guided move's reference leads the joint by at most this (CHOSEN)


def ambiguity_period(j: JointMap) -> float:
    """The joint-side angle a single-turn rotor encoder cannot tell apart after power-up."""
    return 2.0 * math.pi / (j.motor.gear_ratio * j.gear_ratio)


def _pair(v: Any, p: str) -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise ConfigError(p, f"expected [min, max], got {v!r:.60}")
    lo, hi = as_number(v[0], f"{p}[0]"), as_number(v[1], f"{p}[1]")
    if not lo < hi:
        raise ConfigError(p, f"expected min < max, got [{lo:g}, {hi:g}]")
    return lo, hi


def parse_homing(
    d: Any,
    joints: tuple[JointMap, JointMap, JointMap],
    torque_limit: tuple[float, float, float],
    path: str = "homing",
) -> HomingConfig:
    d = section(d, path, required=False)
    check_keys(d, path, {"joints", "power_cycle_gap_cycles", "stall_velocity", "stall_time_s", "lead"})
    jl = d.get("joints") or [{}, {}, {}]
    if not isinstance(jl, list) or len(jl) != 3:
        raise ConfigError(f"{path}.joints", f"expected a list of 3 joints, got {jl!r:.60}")
    out = []
    keys = {"method", "band", "direction", "angle", "pose", "speed", "torque", "max_travel", "backoff"}
    for i, e in enumerate(jl):
        p = f"{path}.joints[{i}]"
        e = section(e, p)
        check_keys(e, p, keys)
        m = choice(e, "method", p, METHODS, "absolute")
        period = ambiguity_period(joints[i])
        band = (-math.inf, math.inf)
        if m == "band":
            if "band" not in e:
                raise ConfigError(f"{p}.band", "missing (expected [min, max], the joint's whole travel)")
            band = _pair(e["band"], f"{p}.band")
            if band[1] - band[0] >= period:
                raise ConfigError(
                    f"{p}.band",
                    f"{band[1] - band[0]:.4f} rad wide, not narrower than one encoder period"
                    f" {period:.4f} rad (2 pi / {joints[i].motor.gear_ratio:g}): use stop or manual",
                )
        direction = e.get("direction", -1)
        if direction not in (1, -1) or isinstance(direction, bool):
            raise ConfigError(f"{p}.direction", f"expected 1 or -1, got {direction!r}")
        if m == "stop" and "angle" not in e:
            raise ConfigError(f"{p}.angle", "missing (expected the joint angle at the stop, rad)")
        torque = number(e, "torque", p, min(2.0, torque_limit[i]), lo=0.0, lo_open=True)
        if torque > torque_limit[i]:
            raise ConfigError(f"{p}.torque", f"{torque:g} N m exceeds the joint's limit {torque_limit[i]:g}")
        out.append(
            JointHoming(
                method=m,
                band=band,
                direction=float(direction),
                angle=number(e, "angle" if m != "manual" else "pose", p, 0.0),
                speed=number(e, "speed", p, 0.2, lo=0.0, lo_open=True, hi=2.0),
                torque=torque,
                max_travel=number(e, "max_travel", p, 1.5, lo=0.0, lo_open=True),
                backoff=number(e, "backoff", p, 0.05, lo=0.0),
            )
        )
    gap = d.get("power_cycle_gap_cycles", 50)
    if isinstance(gap, bool) or not isinstance(gap, int) or not 4 <= gap <= 100_000:
        raise ConfigError(f"{path}.power_cycle_gap_cycles", f"expected an integer 4..100000, got {gap!r}")
    return HomingConfig(
        joints=(out[0], out[1], out[2]),
        power_cycle_gap_cycles=gap,
        stall_velocity=number(d, "stall_velocity", path, 0.02, lo=0.0, lo_open=True),
        stall_time_s=number(d, "stall_time_s", path, 0.05, lo=0.005),
        lead=number(d, "lead", path, 0.05, lo=0.001, hi=0.15),
    )
