"""A real arm's imperfections, one at a time, on both scenarios (issue 26): each case changes the true
plant (or the replies) from the scenario's nominal one, and NDO-BGFTSMC and its ablations run it in
sampled mode. Every figure is the median over SEEDS runs whose start differs by micro-radians, because a
quantized closed loop takes one of a few discrete histories (docs/controller.md 3.1: two starts 1e-12
rad apart differ by tens of percent in one joint's MSE); a single run would compare histories, not
controllers. ``ndoctl simulate --imperfections`` writes the table."""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any

from ndoarm.control.bounds import BOUNDS
from ndoarm.control.compliant import from_mode, link_inertia
from ndoarm.control.model import Vec3
from ndoarm.control.options import BacklashConfig, PayloadConfig, RippleFfConfig
from ndoarm.offline.metrics import metrics, nan_as_inf
from ndoarm.offline.response import mse_after, reversal
from ndoarm.offline.scenario import SimSetup, load_setup
from ndoarm.offline.simulate import late_pattern, simulate

CONTROLLERS = (
    "ndo-bgftsmc",
    "ndo-lsmc",
    "bgftsmc",
    "ndo-nftsmc",
    "ndo-bgftsmc+all",
    "ndo-lsmc+all",
)
# a controller name's options (issue 26, each off in the shipped configs, each as an identification
# would set it): +rff the ripple feed-forward (8m) at the motors' periods, bounded at 10 % of their peak
# torque; +pred a missing reply predicted (8n) for up to the safety's 3 missed replies; +notch the torque
# notch (8o) at a compliant gear's mode; +blc the backlash compensated (8p); +pay the payload estimated
# on line (8q), up to the rating; +all every one of them (notch and blc where the case has their gear)
OPTIONS = ("rff", "pred", "notch", "blc", "pay", "all")
PREDICT = 3
MAX_MISSED = 3  # the safety's max_missed_replies (its default): this many missing replies in a row FAULT
SEEDS = 3  # CHOSEN: runs per figure (their median)
START_STEP = 1.7e-6  # rad, CHOSEN: run s starts at q0 + s x this on every joint (below a reply LSB of 3.8e-4)
# CHOSEN: a compliant joint's rotor, where the arm has none (paper-sim: the paper's model has no armature),
# at a tenth of its link's inertia: the usual servo sizing rule's limit, a load-to-rotor ratio of 10 (an
# AK80-9's 4.9e-3 kg m^2 on paper-sim's 1.66 kg m^2 links is 340: no motor that size drives them)
INERTIA_RATIO = 10.0
NOTCH_BOUND = BOUNDS["notch.frequency_hz"].hi or 0.0  # f T
COMPLIANCE = ((100.0, 0.05), (100.0, 0.3), (300.0, 0.05), (500.0, 0.05), (500.0, 0.3))  # CHOSEN: Hz, zeta
BACKLASH = (1e-3, 3e-3)  # rad of play, CHOSEN: a harmonic drive's 0.3 mrad to a planetary stage's 3
CONTACT_MODE = (500.0, 0.3)  # Hz, zeta, CHOSEN: the teeth in contact, a stiff gear
PAYLOAD_KG = {"paper-sim": (0.5, 1.0), "platform": (0.25, 0.5)}  # CHOSEN: up to link 3's mass, and 0.5 kg


@dataclass(frozen=True, slots=True)
class Imperfection:
    name: str  # e.g. "static 1.5"
    kind: str  # nominal, static, ripple, payload, late, compliance, backlash
    value: float  # the ratio, share, kg, share of late replies, or the gear mode's frequency in Hz
    damping: float = 0.0  # compliance: the mode's damping ratio


def imperfections(scenario: str) -> list[Imperfection]:
    """The cases of the table (CHOSEN ranges: static friction up to 1.5 F_c, ripple 1-5 % of the motor's
    peak torque at its pole pairs x gear ratio, a payload up to the rating, 5-20 % late replies)."""
    out = [Imperfection("nominal", "nominal", 0.0)]
    out += [Imperfection(f"static x{v:g}", "static", v) for v in (1.25, 1.5)]
    out += [Imperfection(f"ripple {v * 100:g} %", "ripple", v) for v in (0.01, 0.03, 0.05)]
    out += [Imperfection(f"payload {v:g} kg", "payload", v) for v in PAYLOAD_KG.get(scenario, (0.25, 0.5))]
    out += [Imperfection(f"late {v * 100:g} %", "late", v) for v in (0.05, 0.2)]
    out += [Imperfection(f"gear {f:g} Hz z {z:g}", "compliance", f, z) for f, z in COMPLIANCE]
    out += [Imperfection(f"backlash {v * 1e3:g} mrad", "backlash", v) for v in BACKLASH]
    return out


def ripple_cycles(setup: SimSetup) -> Vec3:
    """The ripple's fundamental per joint: the motor's pole pairs x its gear ratio (periods per rev)."""
    c = [float(m.pole_pairs * m.gear_ratio) for m in setup.motors]  # the motor table's (0: unknown, none)
    return (c[0], c[1], c[2])


def _share(setup: SimSetup, v: float) -> Vec3:
    m = setup.motors
    return (v * m[0].peak_torque, v * m[1].peak_torque, v * m[2].peak_torque)


def apply(setup: SimSetup, imp: Imperfection) -> SimSetup:
    """The setup with the imperfection in its plant (or its replies); the controller's model unchanged."""
    arm, sc = setup.plant, setup.scenario
    v = imp.value
    if imp.kind == "static":
        arm = replace(arm, static_ratio=(v, v, v))
    elif imp.kind == "ripple":
        arm = replace(arm, ripple=_share(setup, v), ripple_cycles=ripple_cycles(setup))
    elif imp.kind == "payload":
        arm = replace(arm, payload_mass=arm.payload_mass + v)
    elif imp.kind == "late":
        sc = replace(sc, late_replies=v, late_in_row=MAX_MISSED - 1)  # what the daemon runs through
    elif imp.kind == "compliance":  # eq. 2.3d on every joint; a rotor of 1 / INERTIA_RATIO where none
        r, jl = arm.rotor_inertia, link_inertia(arm)
        rotor = tuple(r[j] if r[j] > 0.0 else jl[j] / INERTIA_RATIO for j in (0, 1, 2))
        arm = replace(arm, rotor_inertia=rotor)
        k, b = from_mode(arm, (v, v, v), (imp.damping,) * 3)
        arm = replace(arm, stiffness=k, gear_damping=b)
    elif imp.kind == "backlash":  # eq. 2.3e on every joint, its teeth a stiff gear (CONTACT_MODE)
        r, jl = arm.rotor_inertia, link_inertia(arm)
        arm = replace(
            arm, rotor_inertia=tuple(r[j] if r[j] > 0.0 else jl[j] / INERTIA_RATIO for j in (0, 1, 2))
        )
        k, b = from_mode(arm, (CONTACT_MODE[0],) * 3, (CONTACT_MODE[1],) * 3)
        arm = replace(arm, stiffness=k, gear_damping=b, backlash=(v, v, v))
    elif imp.kind != "nominal":
        raise ValueError(f"unknown imperfection {imp.kind!r}")
    return replace(setup, plant_override=arm, scenario=sc)


def run_one(args: tuple[str, Imperfection, str, int, float | None]) -> dict[str, Any]:
    """One run: per joint MSE after 1 s, torque TV, the largest reversal glitch and its growth (the last
    reversal's glitch over the first's), and stability."""
    scenario, imp, controller, seed, duration = args
    s = load_setup(scenario)
    sc = replace(s.scenario, q0=tuple(x + seed * START_STEP for x in s.scenario.q0), seed=seed)
    if duration is not None:
        sc = replace(sc, duration=duration)
    controller, *opts = controller.split("+")
    if not set(opts) <= set(OPTIONS):
        raise ValueError(f"unknown option in {args[2]!r}: expected +{' +'.join(OPTIONS)}")
    if "all" in opts:
        opts = list(OPTIONS)
    c = s.controller
    if "rff" in opts:
        rff = RippleFfConfig(enabled=True, cycles=ripple_cycles(s), max_amplitude=_share(s, 0.1))
        c = replace(c, ripple_ff=rff)
    if "pred" in opts:
        c = replace(c, predict_missing=PREDICT)
    if "blc" in opts and imp.kind == "backlash":  # the play compensated (8p); band 0.03 % of peak
        c = replace(c, backlash=BacklashConfig(play=(imp.value,) * 3, torque_band=_share(s, 0.0003)))
    if "pay" in opts:  # up to the table's largest payload: the arm's rating (PAYLOAD_KG)
        c = replace(c, payload=PayloadConfig(estimate=True, max_kg=max(PAYLOAD_KG.get(scenario, (0.5,)))))
    if "notch" in opts and imp.kind == "compliance":  # none for a mode at the Nyquist rate or past it
        f = imp.value if imp.value <= NOTCH_BOUND * c.rate_hz else 0.0
        c = replace(c, notch=replace(c.notch, frequency_hz=(f, f, f)))
    run_setup = apply(replace(s, scenario=sc, controller=c), imp)
    tr = simulate(run_setup, controller, "sampled")
    m = metrics(tr)
    rev = reversal(tr)
    run, longest = [0, 0, 0], 0  # the longest run of one joint's missing replies
    lsc = run_setup.scenario
    for fresh in late_pattern(lsc.late_replies, lsc.seed, len(tr.t), lsc.late_in_row):
        run = [0 if f else r + 1 for f, r in zip(fresh, run, strict=True)]
        longest = max(longest, *run)
    each = rev["reversal_glitches_mrad"]
    return {
        "mse": mse_after(tr),
        "tv": list(m["torque_tv"]),
        "glitch": [g if g is not None else float("nan") for g in rev["reversal_glitch_mrad"]],
        "growth": [e[-1] / e[0] if len(e) > 1 and e[0] > 0 else float("nan") for e in each],
        "stable": bool(m["stable"]),
        "would_fault": longest >= MAX_MISSED,  # the daemon FAULTs at max_missed_replies in a row
    }


def table(
    scenarios: Sequence[str],
    controllers: Sequence[str] = CONTROLLERS,
    seeds: int = SEEDS,
    duration: float | None = None,
    jobs: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Every (scenario, imperfection, controller): the medians over the seeds."""
    keys = [(s, imp, c) for s in scenarios for imp in imperfections(s) for c in controllers]
    work = [(s, imp, c, k, duration) for s, imp, c in keys for k in range(seeds)]
    with ProcessPoolExecutor(max_workers=jobs) as ex:
        runs = list(ex.map(run_one, work))
    rows = []
    for i, (s, imp, c) in enumerate(keys):
        rs = runs[i * seeds : (i + 1) * seeds]

        def med(name: str, rs: list[dict[str, Any]] = rs) -> list[float]:  # a diverged run's NaN: the worst
            return [statistics.median(nan_as_inf(r[name][j]) for r in rs) for j in range(3)]

        row = {
            "scenario": s,
            "case": imp.name,
            "controller": c,
            "mse": med("mse"),
            "tv": med("tv"),
            "glitch": med("glitch"),
            "growth": med("growth"),
            "stable": all(r["stable"] for r in rs),
            "would_fault": sum(r["would_fault"] for r in rs),
        }
        rows.append(row)
        if progress:
            progress(f"{s} {imp.name} {c}: MSE " + " ".join(f"{x:.2e}" for x in row["mse"]))
    return rows


def ahead(
    rows: list[dict[str, Any]], other: str = "ndo-lsmc", mine: str = "ndo-bgftsmc"
) -> list[tuple[str, str, int]]:
    """Where NDO-BGFTSMC's MSE is not below ``other``'s: (scenario, case, joint); ``mine`` names the
    NDO-BGFTSMC row (e.g. ``ndo-bgftsmc+all``: with the options of OPTIONS)."""
    by = {(r["scenario"], r["case"], r["controller"]): r for r in rows}
    out = []
    for (s, case, c), r in by.items():
        o = by.get((s, case, other))
        if c == mine and o is not None:
            out += [(s, case, j) for j in range(3) if not r["mse"][j] < o["mse"][j]]
    return out


def format_table(rows: list[dict[str, Any]]) -> str:
    def f3(v: list[float], fmt: str) -> str:
        return " / ".join(format(x, fmt) for x in v)

    lines = [
        "| scenario | case | controller | MSE after 1 s (rad^2) | torque TV (N m/s) | reversal glitch (mrad)"
        " | glitch last / first | stable | runs the daemon would FAULT |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['case']} | {r['controller']} | {f3(r['mse'], '.2e')}"
            f" | {f3(r['tv'], '.0f')} | {f3(r['glitch'], '.2f')} | {f3(r['growth'], '.2f')}"
            f" | {'yes' if r['stable'] else 'NO'} | {r['would_fault']} |"
        )
    return "\n".join(lines) + "\n"
