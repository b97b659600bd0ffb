"""Offline closed-loop simulator: the paper's comparison (NDO-BGFTSMC vs BGFTSMC, NDO-LSMC, NDO-NFTSMC,
plus the CTPD baseline) with the very controller objects the daemon runs (docs/controller.md decision 1).

Two modes:
- ``continuous``: the controller and observer inside the ODE right-hand side, fixed-step RK4 at
  ``scenario.continuous_dt`` (<= 1e-4 s): the paper's Simulink/ode45 setting.
- ``sampled``: ``Controller.step`` at the loop rate with zero-order hold, feedback one sample old and
  quantized to the configured motors' MIT-mode reply resolution, plant RK4 at ``plant_rate_hz``.

Pure computation apart from :func:`run_comparison`, which writes metrics.json, table.md and figures.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.config import (
    ConfigError,
    ControllerConfig,
    check_keys,
    choice,
    deep_merge,
    load_yaml,
    number,
    parse_arm,
    parse_controller,
    parse_hbar,
    resolve_config,
    section,
    vec3,
)
from ndoarm.control.controllers import PAPER_COMPARISON, ArmState, RefSample, make_controller
from ndoarm.model import ArmParams, Vec3, consts, coriolis_times, forward_dynamics, mass_times, terms
from ndoarm.motors import MotorModel
from ndoarm.plant import rk4_hold
from ndoarm.protocol import parse_joints
from ndoarm.trajectory import Sinusoid

MODES = ("continuous", "sampled")
MSE_START_S = 0.245  # FOUND: the tracking error is sampled after 0.245 s (eq. 31)
MSE_SAMPLES = 500  # FOUND: N = 500
STEP_SEARCH = (1.45, 1.75)  # window searched for the disturbance step near 1.57 s (FOUND time)
STEP_HORIZON_S = 0.2  # CHOSEN: settling/overshoot are judged over this long after the step
SETTLE_BAND = 0.05  # 5 % settling (decision 7)


@dataclass(frozen=True, slots=True)
class Scenario:
    duration: float
    q0: Vec3
    trajectory: Sinusoid
    step_time: float
    step_torque: Vec3
    plant_rate_hz: float
    continuous_dt: float
    use_motor_torque_limits: bool


@dataclass(frozen=True, slots=True)
class SimSetup:
    name: str
    arm: ArmParams  # the true plant
    controller: ControllerConfig
    scenario: Scenario
    motors: tuple[MotorModel, MotorModel, MotorModel]


def parse_scenario(d: Any, path: str = "scenario") -> Scenario:
    d = section(d, path)
    check_keys(
        d,
        path,
        {
            "duration",
            "q0",
            "trajectory",
            "disturbance_step",
            "plant_rate_hz",
            "continuous_dt",
            "use_motor_torque_limits",
        },
    )
    tp = f"{path}.trajectory"
    tr = section(d.get("trajectory"), tp)
    check_keys(tr, tp, {"kind", "amplitude", "omega", "phase", "offset"})
    choice(tr, "kind", tp, ("sinusoid",), "sinusoid")
    traj = Sinusoid(
        amplitude=vec3(tr, "amplitude", tp, (1.0, 1.0, 1.0)),
        omega=vec3(tr, "omega", tp, (1.0, 1.0, 1.0), lo=0.0),
        phase=vec3(tr, "phase", tp, (0.0, 0.0, 0.0)),
        offset=vec3(tr, "offset", tp, (0.0, 0.0, 0.0)),
    )
    sp = f"{path}.disturbance_step"
    st = section(d.get("disturbance_step"), sp, required=False)
    check_keys(st, sp, {"time", "torque"})
    use_lim = d.get("use_motor_torque_limits", False)
    if not isinstance(use_lim, bool):
        raise ConfigError(f"{path}.use_motor_torque_limits", f"expected true or false, got {use_lim!r}")
    dt = number(d, "continuous_dt", path, 1e-4, lo=0.0, lo_open=True, hi=1e-4)
    return Scenario(
        duration=number(d, "duration", path, 10.0, lo=0.5, hi=3600.0),
        q0=vec3(d, "q0", path, (0.0, 0.0, 0.0)),
        trajectory=traj,
        step_time=number(st, "time", sp, 1.57, lo=0.0),
        step_torque=vec3(st, "torque", sp, (0.0, 0.0, 0.0)),
        plant_rate_hz=number(d, "plant_rate_hz", path, 10000.0, lo=1000.0),
        continuous_dt=dt,
        use_motor_torque_limits=use_lim,
    )


def load_setup(name_or_path: str, mode: str = "sampled") -> SimSetup:
    """The setup for a mode. ``continuous`` applies the config's ``continuous_overrides`` (the paper's
    Table 2 gains, where they differ from the 1 kHz ones) on top of ``controller``."""
    path = resolve_config(name_or_path)
    d = load_yaml(path)
    hbar = parse_hbar(d.get("model_error"))
    ctrl_d = d.get("controller")
    over = d.get("continuous_overrides")
    if over is not None:
        section(over, "continuous_overrides")
        if mode == "continuous":
            ctrl_d = deep_merge(ctrl_d or {}, over)
    path_name = "controller" if mode != "continuous" or over is None else "controller+continuous_overrides"
    ctrl = parse_controller(ctrl_d, path_name, hbar=hbar)
    return SimSetup(
        name=path.stem,
        arm=parse_arm(d.get("arm")),
        controller=ctrl,
        scenario=parse_scenario(d.get("scenario")),
        motors=tuple(j.motor for j in parse_joints(d.get("joints"))),
    )


@dataclass(slots=True)
class Trace:
    """One closed-loop run. Arrays of shape (N,) or (N, 3), logged at the controller's sample instants
    (sampled) or at every RK4 step (continuous). D is the true lumped disturbance of eq. 3,
    D = M0 qdd + C0 qd + G0 - tau, evaluated on the true state."""

    controller: str
    mode: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    tau: np.ndarray
    dhat: np.ndarray
    D: np.ndarray
    s: np.ndarray
    has_observer: bool
    wall_s: float


def _torque_limit(setup: SimSetup) -> Vec3:
    lim = setup.controller.torque_limit
    if setup.scenario.use_motor_torque_limits:
        m = setup.motors
        lim = (min(lim[0], m[0].peak_torque), min(lim[1], m[1].peak_torque), min(lim[2], m[2].peak_torque))
    return lim


def _disturbance(setup: SimSetup, with_step: bool) -> Callable[[float], Vec3]:
    sc = setup.scenario
    step = sc.step_torque if with_step else (0.0, 0.0, 0.0)
    zero = (0.0, 0.0, 0.0)

    def tau_d(t: float) -> Vec3:
        return step if t >= sc.step_time else zero

    return tau_d


def _true_disturbance(nom_k: Any, q: Vec3, qd: Vec3, qdd: Vec3, tau: Vec3) -> Vec3:
    t = terms(nom_k, q[1], q[2])
    m = mass_times(t, qdd)
    c = coriolis_times(t, qd, qd)
    return (m[0] + c[0] - tau[0], m[1] + c[1] + t.G2 - tau[1], m[2] + c[2] + t.G3 - tau[2])


def simulate(setup: SimSetup, controller: str, mode: str, with_step: bool = False) -> Trace:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    from dataclasses import replace

    cfg = replace(setup.controller, torque_limit=_torque_limit(setup))
    ctrl = make_controller(cfg, setup.arm, controller)
    wall = time.perf_counter()
    out = (_continuous if mode == "continuous" else _sampled)(setup, ctrl, _disturbance(setup, with_step))
    wall = time.perf_counter() - wall
    return Trace(controller, mode, *out, has_observer=ctrl.observer is not None, wall_s=wall)


def _continuous(setup: SimSetup, ctrl: Any, tau_d: Callable[[float], Vec3]) -> tuple[np.ndarray, ...]:
    sc = setup.scenario
    arm = setup.arm
    k_true = consts(arm)
    k_nom = ctrl.k
    traj = sc.trajectory
    dt = sc.continuous_dt
    n = round(sc.duration / dt)
    ctrl.reset(ArmState(sc.q0, (0.0, 0.0, 0.0)))
    obs = ctrl.observer
    z0 = obs.z if obs is not None else (0.0, 0.0, 0.0)
    log = np.empty((n + 1, 25))

    def rhs(t: float, x: Sequence[float]) -> tuple[tuple[float, ...], tuple[Vec3, Vec3, RefSample, Vec3]]:
        q = (x[0], x[1], x[2])
        qd = (x[3], x[4], x[5])
        ref = traj.at(t)
        tau, zd, dhat = ctrl.continuous(ArmState(q, qd), ref, (x[6], x[7], x[8]))
        d = tau_d(t)
        qdd = forward_dynamics(arm, k_true, q, qd, (tau[0] + d[0], tau[1] + d[1], tau[2] + d[2]))
        return (*qd, *qdd, *zd), (tau, dhat, ref, qdd)

    x = (*sc.q0, 0.0, 0.0, 0.0, *z0)
    for i in range(n + 1):
        t = i * dt
        k1, (tau, dhat, ref, qdd) = rhs(t, x)
        q, qd = x[0:3], x[3:6]
        D = _true_disturbance(k_nom, q, qd, qdd, tau)
        log[i] = (t, *q, *qd, *ref.q, *ref.qd, *tau, *dhat, *D, *ctrl.last_s)
        if i == n:
            break
        h = 0.5 * dt
        k2, _ = rhs(t + h, [a + h * b for a, b in zip(x, k1, strict=True)])
        k3, _ = rhs(t + h, [a + h * b for a, b in zip(x, k2, strict=True)])
        k4, _ = rhs(t + dt, [a + dt * b for a, b in zip(x, k3, strict=True)])
        x = tuple(
            a + dt / 6.0 * (b1 + 2.0 * (b2 + b3) + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
        )
    return _split(log)


def _sampled(setup: SimSetup, ctrl: Any, tau_d: Callable[[float], Vec3]) -> tuple[np.ndarray, ...]:
    sc = setup.scenario
    arm = setup.arm
    k_true = consts(arm)
    k_nom = ctrl.k
    T = ctrl.dt
    n = round(sc.duration / T)
    sub = max(1, math.ceil(sc.plant_rate_hz * T - 1e-9))
    h = T / sub
    pos = [m.position for m in setup.motors]
    vel = [m.velocity for m in setup.motors]
    traj = sc.trajectory

    def measure(x: Sequence[float]) -> ArmState:
        return ArmState(
            (pos[0].quantize(x[0]), pos[1].quantize(x[1]), pos[2].quantize(x[2])),
            (vel[0].quantize(x[3]), vel[1].quantize(x[4]), vel[2].quantize(x[5])),
        )

    x = (*sc.q0, 0.0, 0.0, 0.0)
    y = measure(x)  # the reply to the previous command: one sample old
    ctrl.reset(y)
    log = np.empty((n + 1, 25))
    for i in range(n + 1):
        t = i * T
        ref = traj.at(t)
        tau = ctrl.step(y, ref)
        d = tau_d(t)
        tau_in = (tau[0] + d[0], tau[1] + d[1], tau[2] + d[2])
        q, qd = x[0:3], x[3:6]
        qdd = forward_dynamics(arm, k_true, q, qd, tau_in)
        D = _true_disturbance(k_nom, q, qd, qdd, tau)
        log[i] = (t, *q, *qd, *ref.q, *ref.qd, *tau, *ctrl.last_dhat, *D, *ctrl.last_s)
        if i == n:
            break
        y = measure(x)
        x = rk4_hold(arm, x, tau_in, h, sub)
    return _split(log)


def _split(log: np.ndarray) -> tuple[np.ndarray, ...]:
    return (
        log[:, 0],
        log[:, 1:4],
        log[:, 4:7],
        log[:, 7:10],
        log[:, 10:13],
        log[:, 13:16],
        log[:, 16:19],
        log[:, 19:22],
        log[:, 22:25],
    )


# --- metrics (decision 7) -------------------------------------------------------------------------


def _step_response(tr: Trace, j: int) -> tuple[float, float] | None:
    """5 % settling time (s) and overshoot (% of the jump) of D_hat after the disturbance step near
    1.57 s; None when there is no observer or no step.

    The step is the Coulomb flip at the velocity reversal (controller.md 2.2); a joint's velocity can
    cross zero more than once, so the step spans every sample in STEP_SEARCH whose jump of D is at least
    half the largest. Jump J = D after the last flip - D before the first; settling = time from the first
    flip until |D_hat - D| stays within 5 % of |J| (judged over STEP_HORIZON_S); overshoot = largest
    (D_hat - D) sgn(J) after the last flip, in % of |J|.
    """
    if not tr.has_observer:
        return None
    t = tr.t
    i0, i1 = (int(i) for i in np.searchsorted(t, STEP_SEARCH))
    dD = np.abs(np.diff(tr.D[i0:i1, j]))
    if dD.size == 0 or dD.max() < 1e-9:
        return None
    flips = np.nonzero(dD >= 0.5 * dD.max())[0]
    ia = i0 + int(flips[0]) + 1  # first sample after the first flip
    ib = i0 + int(flips[-1]) + 1  # first sample after the last flip
    jump = tr.D[ib, j] - tr.D[ia - 1, j]
    if abs(jump) < 1e-9:
        return None
    iend = int(np.searchsorted(t, t[ib] + STEP_HORIZON_S))
    err = (tr.dhat[ia:iend, j] - tr.D[ia:iend, j]) * math.copysign(1.0, jump)
    outside = np.nonzero(np.abs(err) > SETTLE_BAND * abs(jump))[0]
    settle = 0.0 if outside.size == 0 else float(t[ia + outside[-1] + 1] - t[ia - 1])
    overshoot = max(0.0, float(err[ib - ia :].max())) / abs(jump) * 100.0
    return settle, overshoot


def _stable(t: np.ndarray, e: np.ndarray, finite: bool) -> bool:
    """Bounded and not growing: finite, |e| < pi after 1 s, and the largest |e| of the last fifth of the
    run at most 1.5 x (+1 mrad) the largest |e| over 1..3 s (CHOSEN criterion)."""
    if not finite:
        return False
    ae = np.abs(e).max(axis=1)
    early = ae[(t >= 1.0) & (t <= 3.0)].max()
    late = ae[t >= t[-1] * 0.8].max()
    return bool(ae[t >= 1.0].max() < math.pi and late <= 1.5 * early + 1e-3)


def metrics(tr: Trace) -> dict[str, Any]:
    e = tr.q - tr.q_ref
    ts = np.linspace(MSE_START_S, tr.t[-1], MSE_SAMPLES)
    es = np.stack([np.interp(ts, tr.t, e[:, j]) for j in range(3)], axis=1)
    mse = (es**2).mean(axis=0)  # eq. 31
    after1 = tr.t >= 1.0
    late = tr.t >= MSE_START_S
    tv = np.abs(np.diff(tr.tau[late], axis=0)).sum(axis=0) / (tr.t[-1] - MSE_START_S)
    steps = [_step_response(tr, j) for j in range(3)]
    finite = bool(np.isfinite(tr.q).all() and np.isfinite(tr.tau).all())
    return {
        "mse": mse.tolist(),
        "rms": np.sqrt(mse).tolist(),
        "max_abs_error_after_1s": np.abs(e[after1]).max(axis=0).tolist(),
        "peak_torque": np.abs(tr.tau).max(axis=0).tolist(),
        "peak_torque_after_0245": np.abs(tr.tau[late]).max(axis=0).tolist(),
        "torque_tv": tv.tolist(),
        "ndo_settling_s": None if steps[0] is None else [s[0] if s else None for s in steps],
        "ndo_overshoot_pct": None if steps[0] is None else [s[1] if s else None for s in steps],
        "stable": _stable(tr.t, e, finite),
        "wall_s": tr.wall_s,
    }


# --- the comparison --------------------------------------------------------------------------------


def _run_one(args: tuple[str, str, str, bool]) -> tuple[str, Trace]:
    setup_name, controller, mode, with_step = args
    return controller, simulate(load_setup(setup_name, mode), controller, mode, with_step)


def run_comparison(
    scenario: str,
    controllers: Sequence[str],
    mode: str,
    out_dir: str | Path,
    *,
    with_step: bool = False,
    jobs: int | None = None,
    figures: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Simulate each controller, write DIR/metrics.json, DIR/table.md and figures; return the metrics."""
    setup = load_setup(scenario, mode)  # validate once, in this process, before forking
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(controllers)))
    traces: dict[str, Trace] = {}
    args = [(scenario, c, mode, with_step) for c in controllers]
    t0 = time.perf_counter()
    if jobs == 1:
        for i, a in enumerate(args, 1):
            name, tr = _run_one(a)
            traces[name] = tr
            if progress:
                progress(f"[{i}/{len(args)}] {name} ({mode}) done in {tr.wall_s:.1f} s")
    else:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = [ex.submit(_run_one, a) for a in args]
            for i, f in enumerate(as_completed(futs), 1):
                name, tr = f.result()
                traces[name] = tr
                if progress:
                    progress(f"[{i}/{len(args)}] {name} ({mode}) done in {tr.wall_s:.1f} s")
    result: dict[str, Any] = {
        "scenario": setup.name,
        "mode": mode,
        "disturbance_step": with_step,
        "controllers": {c: metrics(traces[c]) for c in controllers},
        "wall_s": time.perf_counter() - t0,
    }
    (out / "metrics.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / "table.md").write_text(format_table(result))
    if figures:
        from ndoarm.figures import comparison_figures

        comparison_figures({c: traces[c] for c in controllers}, out)
    return result


def format_table(result: dict[str, Any]) -> str:
    """The paper's Table 3 layout (MSE per joint per controller), the percentage by which NDO-BGFTSMC
    lowers each other controller's MSE, and the supporting metrics."""
    ctl = result["controllers"]
    lines = [
        f"# {result['scenario']} / {result['mode']}"
        + (" / with explicit disturbance step" if result.get("disturbance_step") else ""),
        "",
        "| controller | MSE joint 1 (rad^2) | MSE joint 2 (rad^2) | MSE joint 3 (rad^2) |",
        "|---|---|---|---|",
    ]
    for name, m in ctl.items():
        lines.append(f"| {name} | " + " | ".join(f"{v:.3e}" for v in m["mse"]) + " |")
    ref = ctl.get("ndo-bgftsmc")
    if ref is not None and len(ctl) > 1:
        lines += [
            "",
            "MSE reduction of NDO-BGFTSMC against each controller, (MSE_other - MSE_ndo) / MSE_other:",
            "",
            "| against | joint 1 | joint 2 | joint 3 |",
            "|---|---|---|---|",
        ]
        for name, m in ctl.items():
            if name == "ndo-bgftsmc":
                continue
            red = [
                (o - r) / o * 100.0 if o > 0 else float("nan")
                for o, r in zip(m["mse"], ref["mse"], strict=True)
            ]
            lines.append(f"| {name} | " + " | ".join(f"{v:.1f} %" for v in red) + " |")
    lines += [
        "",
        "| controller | max abs e after 1 s (rad) | peak torque (N m) | torque TV after 0.245 s (N m/s) "
        "| NDO 5 % settling (s) | NDO overshoot (%) | stable |",
        "|---|---|---|---|---|---|---|",
    ]

    def fmt(v: list[float | None] | None, f: str) -> str:
        if v is None:
            return "-"
        return " / ".join("-" if x is None else format(x, f) for x in v)

    for name, m in ctl.items():
        lines.append(
            f"| {name} | {fmt(m['max_abs_error_after_1s'], '.1e')} | {fmt(m['peak_torque'], '.1f')} "
            f"| {fmt(m['torque_tv'], '.0f')} | {fmt(m['ndo_settling_s'], '.3f')} "
            f"| {fmt(m['ndo_overshoot_pct'], '.1f')} | {'yes' if m['stable'] else 'NO'} |"
        )
    return "\n".join(lines) + "\n"


def default_controllers(spec: str) -> list[str]:
    from ndoarm.control.controllers import CONTROLLERS

    if spec == "all":
        return [*PAPER_COMPARISON, "ctpd"]
    if spec == "paper":
        return list(PAPER_COMPARISON)
    names = [s.strip() for s in spec.split(",") if s.strip()]
    for n in names:
        if n not in CONTROLLERS:
            raise ValueError(
                f"unknown controller {n!r}; expected all, paper or some of {', '.join(CONTROLLERS)}"
            )
    return names


def stderr_progress(msg: str) -> None:
    if sys.stderr.isatty():
        sys.stderr.write(msg + "\n")
        sys.stderr.flush()
