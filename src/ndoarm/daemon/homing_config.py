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
from typing import Annotated, Any, Literal

from ndoarm.config import ConfigError, FieldError, Key, Pair, load
from ndoarm.motor.joints import JointMap

METHODS = ("absolute", "band", "stop", "manual")
MIT_RAD = 12.5  # the widest position an MIT-mode reply carries (motor/table.py)
WIDE = f"bound CHOSEN: +-{MIT_RAD:g} rad, the widest position an MIT reply carries"
TURN = 2.0 * math.pi


Band = Annotated[Pair, Key("", "rad", -MIT_RAD, MIT_RAD, expect="[min, max] (rad)")]


@dataclass(frozen=True, slots=True)
class JointHomingEntry:
    """One joint's entry of ``homing.joints`` as the config gives it (``pose`` for manual, ``angle`` for
    stop, ``band`` for band); ``joint()`` is the hot path's JointHoming."""

    method: Annotated[
        str,
        Key("how the joint's angle is established after a motor power-up (docs/safety.md)", choices=METHODS),
    ] = "absolute"
    band: Annotated[
        Band | None,
        Key("band: the joint's whole travel, narrower than one encoder period (required)", "rad"),
    ] = None
    direction: Annotated[Literal[1, -1], Key("stop: the direction of the guided move", expect="1 or -1")] = -1
    angle: Annotated[
        float | None, Key(f"stop: the joint angle at the stop (required); {WIDE}", "rad", -MIT_RAD, MIT_RAD)
    ] = None
    pose: Annotated[
        float, Key(f"manual: the default pose of ndoctl zero; {WIDE}", "rad", -MIT_RAD, MIT_RAD)
    ] = 0.0
    speed: Annotated[
        float,
        Key(
            "stop: the guided move's speed (CHOSEN: slow enough to stop on a stall)",
            "rad/s",
            0.0,
            2.0,
            lo_open=True,
        ),
    ] = 0.2
    torque: Annotated[
        float,
        Key(
            "stop: the torque cap while seeking (CHOSEN: above friction + gravity, below harm); at most the"
            " joint's torque limit",
            "N m",
            0.0,
            lo_open=True,
            default_note="min(2, the joint's safety.torque_limit)",
        ),
    ] = 2.0
    max_travel: Annotated[
        float,
        Key(
            "stop: moved this far without a stall -> homing fails (CHOSEN; bound CHOSEN: one turn)",
            "rad",
            0.0,
            TURN,
            lo_open=True,
        ),
    ] = 1.5
    backoff: Annotated[
        float, Key("stop: moved back off the stop once found (CHOSEN; bound CHOSEN: 1 rad)", "rad", 0.0, 1.0)
    ] = 0.05

    def __post_init__(self) -> None:
        if self.method == "band" and self.band is None:
            raise FieldError("band", "missing (expected [min, max], the joint's whole travel)")
        if self.band is not None and not self.band[0] < self.band[1]:
            raise FieldError("band", f"expected min < max, got [{self.band[0]:g}, {self.band[1]:g}]")
        if self.method == "stop" and self.angle is None:
            raise FieldError("angle", "missing (expected the joint angle at the stop, rad)")

    def joint(self) -> JointHoming:
        return JointHoming(
            method=self.method,
            band=self.band if self.method == "band" and self.band is not None else _J.band,
            direction=float(self.direction),
            angle=self.pose if self.method == "manual" else (_J.angle if self.angle is None else self.angle),
            speed=self.speed,
            torque=self.torque,
            max_travel=self.max_travel,
            backoff=self.backoff,
        )


@dataclass(frozen=True, slots=True)
class HomingSection:
    """The ``homing:`` section as the config gives it; ``config()`` is the hot path's HomingConfig."""

    joints: Annotated[
        tuple[JointHomingEntry, JointHomingEntry, JointHomingEntry],
        Key("each joint's homing", expect="a list of 3 joints"),
    ] = (JointHomingEntry(),) * 3
    power_cycle_gap_cycles: Annotated[
        int,
        Key(
            "a joint silent this many cycles in a row may have lost power: unhomed (CHOSEN: 50 ms at 1 kHz,"
            " far beyond a dropped reply, well below a motor's boot time)",
            "cycles",
            4,
            100_000,
        ),
    ] = 50
    stall_velocity: Annotated[
        float,
        Key(
            "stall: |qd| below this with the torque at its cap (CHOSEN: ~1 velocity LSB of an AK80-9 reply at"
            " the joint; bound CHOSEN: the guided move's fastest speed)",
            "rad/s",
            0.0,
            2.0,
            lo_open=True,
        ),
    ] = 0.02
    stall_time_s: Annotated[
        float, Key("stall: that for this long (CHOSEN; bound CHOSEN: 2 s pushing on a stop)", "s", 0.005, 2.0)
    ] = 0.05
    lead: Annotated[
        float, Key("the guided move's reference leads the joint by at most this (CHOSEN)", "rad", 0.001, 0.15)
    ] = 0.05

    def config(self) -> HomingConfig:
        return HomingConfig(
            joints=(self.joints[0].joint(), self.joints[1].joint(), self.joints[2].joint()),
            power_cycle_gap_cycles=self.power_cycle_gap_cycles,
            stall_velocity=self.stall_velocity,
            stall_time_s=self.stall_time_s,
            lead=self.lead,
        )


_E, _S = JointHomingEntry(), HomingSection()  # the defaults, written once (the schema's)


@dataclass(frozen=True, slots=True)
class JointHoming:
    """One joint's homing as the loop uses it (the keys' meaning, bounds and defaults: JointHomingEntry)."""

    method: str = _E.method
    band: Pair = (-math.inf, math.inf)  # band: the joint's travel; elsewhere unbounded
    direction: float = float(_E.direction)  # stop: the direction of the guided move (+1 / -1)
    angle: float = _E.pose  # stop: the joint angle at the stop; manual: the default pose
    speed: float = _E.speed
    torque: float = _E.torque
    max_travel: float = _E.max_travel
    backoff: float = _E.backoff


_J = JointHoming()


@dataclass(frozen=True, slots=True)
class HomingConfig:
    """The ``homing:`` section as the loop uses it (the keys: HomingSection)."""

    joints: tuple[JointHoming, JointHoming, JointHoming] = (JointHoming(), JointHoming(), JointHoming())
    power_cycle_gap_cycles: int = _S.power_cycle_gap_cycles
    stall_velocity: float = _S.stall_velocity
    stall_time_s: float = _S.stall_time_s
    lead: float = _S.lead


def ambiguity_period(j: JointMap) -> float:
    """The joint-side angle a single-turn rotor encoder cannot tell apart after power-up."""
    return 2.0 * math.pi / (j.motor.gear_ratio * j.gear_ratio)


def with_torque_defaults(d: Any, torque_limit: tuple[float, ...]) -> Any:
    """The section with each joint's seek torque defaulting to min(2 N m, its torque limit) (the
    schema's default capped), every joint's entry there (three at rest when none is given)."""
    if not (isinstance(d, dict) or d is None):
        return d  # the schema refuses it, naming the section
    d = dict(d or {})
    if d.get("joints") in (None, []):
        d["joints"] = [{}, {}, {}]
    if isinstance(d["joints"], list):
        d["joints"] = [dict(e) if isinstance(e, dict) else e for e in d["joints"]]
        for e, lim in zip(d["joints"], torque_limit, strict=False):
            if isinstance(e, dict) and isinstance(lim, int | float) and not isinstance(lim, bool):
                e.setdefault("torque", min(_E.torque, lim))
    return d


def parse_homing(
    d: Any,
    joints: tuple[JointMap, JointMap, JointMap],
    torque_limit: tuple[float, float, float],
    path: str = "homing",
) -> HomingConfig:
    """The section against the schema, each joint's torque defaulting to min(2, its torque limit) and
    within it, and each band narrower than the joint's encoder period; ConfigError naming the key
    otherwise."""
    h = load(HomingSection, with_torque_defaults(d, torque_limit), path).config()
    for i, (jh, j, lim) in enumerate(zip(h.joints, joints, torque_limit, strict=True)):
        p = f"{path}.joints[{i}]"
        period = ambiguity_period(j)
        if jh.method == "band" and jh.band[1] - jh.band[0] >= period:
            raise ConfigError(
                f"{p}.band",
                f"{jh.band[1] - jh.band[0]:.4f} rad wide, not narrower than one encoder period"
                f" {period:.4f} rad (2 pi / {j.motor.gear_ratio:g}): use stop or manual",
            )
        if jh.torque > lim:
            raise ConfigError(f"{p}.torque", f"{jh.torque:g} N m exceeds the joint's limit {lim:g}")
    return h
