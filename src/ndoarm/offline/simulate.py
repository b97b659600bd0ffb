"""Offline closed-loop simulator: the paper's comparison (NDO-BGFTSMC vs BGFTSMC, NDO-LSMC, NDO-NFTSMC,
plus the CTPD baseline) with the very controller objects the daemon runs (docs/controller.md decision 1).

Two modes:
- ``continuous``: the controller and observer inside the ODE right-hand side, fixed-step RK4 at
  ``scenario.continuous_dt`` (<= 1e-4 s): the paper's Simulink/ode45 setting.
- ``sampled``: ``Controller.step`` at the loop rate with zero-order hold, feedback one sample old and
  quantized to the configured motors' MIT-mode reply resolution, the plant (control/plant.py, with
  stick-slip friction: docs/controller.md eq. 2.3a) stepped at ``plant_rate_hz``.

Pure computation (offline/compare.py writes the files).
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ndoarm.control import compliant
from ndoarm.control.controllers import ArmState, RefSample, make_controller
from ndoarm.control.model import Vec3, consts, coriolis_times, forward_dynamics, mass_times, terms
from ndoarm.control.observer import NDO
from ndoarm.control.plant import plant_accel, rk4_hold
from ndoarm.offline.scenario import MODES, SimSetup
from ndoarm.offline.trace import Trace
from ndoarm.trajectory import Sinusoid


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


VARIANTS = ("run", "clean_step", "hold")
STICK_V = 0.01  # rad/s, CHOSEN: continuous mode takes fine steps while a joint is this close to sticking
FINE_AFTER = 8  # CHOSEN: fine steps after a coarse step was refused (doubled while refusals repeat)


def variant_setup(setup: SimSetup, variant: str) -> SimSetup:
    """``run``: the scenario; ``clean_step``: the same with the known external step (and not the paper's
    step); ``hold``: a static hold at q0 from rest for ``hold_s`` (docs/controller.md 5.5)."""
    sc = setup.scenario
    if variant == "clean_step":
        sc = replace(sc, step_time=sc.clean_step_time, step_torque=sc.clean_step_torque)
    elif variant == "hold":
        traj = Sinusoid(amplitude=(0.0, 0.0, 0.0), offset=sc.q0)
        sc = replace(sc, trajectory=traj, duration=sc.hold_s, step_torque=(0.0, 0.0, 0.0))
    elif variant != "run":
        raise ValueError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    return replace(setup, scenario=sc)


def reply_lsb(setup: SimSetup) -> tuple[Vec3, Vec3]:
    """The replies' (position, velocity) resolution per joint: what the sampled mode quantizes to."""
    m = setup.motors
    return (
        (m[0].position.lsb, m[1].position.lsb, m[2].position.lsb),
        (m[0].velocity.lsb, m[1].velocity.lsb, m[2].velocity.lsb),
    )


def torque_lsb(setup: SimSetup) -> Vec3:
    """The torque frame's resolution per joint (N m): the smallest change a command can carry (5.5)."""
    m = setup.motors
    return (m[0].torque.lsb, m[1].torque.lsb, m[2].torque.lsb)


def simulate(
    setup: SimSetup, controller: str, mode: str, with_step: bool = False, variant: str = "run"
) -> Trace:
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if mode == "continuous" and compliant.compliant(setup.plant):
        raise ValueError("the continuous mode has a rigid plant: a compliant arm (eq. 2.3d) runs 'sampled'")
    setup = variant_setup(setup, variant)
    with_step = with_step or variant == "clean_step"
    cfg = replace(setup.controller, torque_limit=_torque_limit(setup))
    lsb = reply_lsb(setup) if setup.scenario.quantize else None
    ctrl = make_controller(cfg, setup.arm, controller, reply_lsb=lsb)
    wall = time.perf_counter()
    contacts: list[tuple[float, int, float]] = []
    run = _continuous if mode == "continuous" else _sampled
    out = run(setup, ctrl, _disturbance(setup, with_step), contacts)
    wall = time.perf_counter() - wall
    return Trace(
        controller, mode, *out, has_observer=ctrl.observer is not None, wall_s=wall, contacts=contacts
    )


def _continuous(
    setup: SimSetup, ctrl: Any, tau_d: Callable[[float], Vec3], contacts: list[Any]
) -> tuple[np.ndarray, ...]:
    sc = setup.scenario
    arm = setup.plant
    k_true = consts(arm)
    k_nom = ctrl.k
    traj = sc.trajectory
    dt = sc.continuous_dt
    n = round(sc.duration / dt)
    ctrl.reset(ArmState(sc.q0, (0.0, 0.0, 0.0)))
    obs = ctrl.observer
    z0 = obs.z if obs is not None else (0.0, 0.0, 0.0)
    log = np.empty((n + 1, 25))

    last: list[Any] = [None, None]  # the reference at the last time asked (RK4 asks each one twice)

    def rhs(t: float, x: Sequence[float]) -> tuple[tuple[float, ...], tuple[Vec3, Vec3, RefSample, Vec3]]:
        q = (x[0], x[1], x[2])
        qd = (x[3], x[4], x[5])
        if last[0] == t:
            ref = last[1]
        else:
            ref = last[1] = traj.at(t)
            last[0] = t
        tau, zd, dhat = _continuous_law(ctrl, ArmState(q, qd), ref, (x[6], x[7], x[8]))
        d = tau_d(t)
        qdd = forward_dynamics(arm, k_true, q, qd, (tau[0] + d[0], tau[1] + d[1], tau[2] + d[2]))
        return (*qd, *qdd, *zd), (tau, dhat, ref, qdd)

    def rk4(t: float, x: tuple[float, ...], k1: tuple[float, ...], h2: float) -> tuple[float, ...]:
        h = 0.5 * h2
        k2, _ = rhs(t + h, [a + h * b for a, b in zip(x, k1, strict=True)])
        k3, _ = rhs(t + h, [a + h * b for a, b in zip(x, k2, strict=True)])
        k4, _ = rhs(t + h2, [a + h2 * b for a, b in zip(x, k3, strict=True)])
        return tuple(
            a + h2 / 6.0 * (b1 + 2.0 * (b2 + b3) + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
        )

    # CHOSEN (docs/controller.md 3.2): steps of `coarsen` x dt, each redone as one step of dt when a
    # joint velocity or a sliding variable changes sign over it, or a joint is near sticking (the
    # Coulomb friction and the reaching law's sgn(s) are discontinuities RK4 cannot step across);
    # coarsen = 1 is the fixed-step RK4 reference
    big = sc.continuous_coarsen
    x = (*sc.q0, 0.0, 0.0, 0.0, *z0)
    i = rows = fine_until = 0
    backoff = FINE_AFTER
    sgn_law = ctrl.sgn_reaching  # the reaching law switches on sgn(s): a discontinuity at s = 0
    while True:
        t = i * dt
        k1, (tau, dhat, ref, qdd) = rhs(t, x)
        q, qd = x[0:3], x[3:6]
        D = _true_disturbance(k_nom, q, qd, qdd, tau)
        log[rows] = (t, *q, *qd, *ref.q, *ref.qd, *tau, *dhat, *D, *ctrl.last_s)
        rows += 1
        if i >= n:
            break
        if big > 1 and i >= fine_until and i + big <= n and min(abs(v) for v in qd) > STICK_V:
            s0 = ctrl.last_s
            xb = rk4(t, x, k1, big * dt)
            s1 = ctrl.last_s  # s at the last stage: the reaching law's sgn(s) is a discontinuity too
            if (
                min(abs(xb[3]), abs(xb[4]), abs(xb[5])) > STICK_V
                and (xb[3] > 0.0) == (x[3] > 0.0)
                and (xb[4] > 0.0) == (x[4] > 0.0)
                and (xb[5] > 0.0) == (x[5] > 0.0)
                and (
                    not sgn_law
                    or (
                        (s1[0] > 0.0) == (s0[0] > 0.0)
                        and (s1[1] > 0.0) == (s0[1] > 0.0)
                        and (s1[2] > 0.0) == (s0[2] > 0.0)
                    )
                )
            ):
                x = xb
                i += big
                backoff = FINE_AFTER
                continue
            # a discontinuity nearby: no retry for a while, longer each time (a chattering sgn(s))
            fine_until = i + backoff
            backoff = min(2 * backoff, 512)
        x = rk4(t, x, k1, dt)
        i += 1
    return _split(log[:rows])


_ZERO: Vec3 = (0.0, 0.0, 0.0)


def _continuous_law(ctrl: Any, state: ArmState, ref: RefSample, z: Vec3) -> tuple[Vec3, Vec3, Vec3]:
    """The continuous-time controller for the ODE's right-hand side: given the observer state z, (the
    saturated tau, dZ/dt, D_hat). The same law as the controller's ``step``."""
    obs = ctrl.observer
    if obs is None:
        return ctrl.saturate(ctrl.law(state, ref, _ZERO)), _ZERO, _ZERO
    if not isinstance(obs, NDO):
        raise ValueError("observer.kind momentum is discrete: the continuous mode runs 'paper'")
    p = obs.p(state.qd)
    dhat = (z[0] + p[0], z[1] + p[1], z[2] + p[2])
    tau = ctrl.saturate(ctrl.law(state, ref, dhat))
    t = terms(ctrl.k, state.q[1], state.q[2])
    return tau, obs.derivative(t, coriolis_times(t, state.qd, state.qd), state.qd, tau, z), dhat


def _sampled(
    setup: SimSetup, ctrl: Any, tau_d: Callable[[float], Vec3], contacts: list[Any]
) -> tuple[np.ndarray, ...]:
    """``contacts`` collects the detector's reports (t, joint, residual); the run goes on (8j)."""
    sc = setup.scenario
    arm = setup.plant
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
        if not sc.quantize:
            return ArmState((x[0], x[1], x[2]), (x[3], x[4], x[5]))
        return ArmState(
            (pos[0].quantize(x[0]), pos[1].quantize(x[1]), pos[2].quantize(x[2])),
            (vel[0].quantize(x[3]), vel[1].quantize(x[4]), vel[2].quantize(x[5])),
        )

    gear = compliant.gear(arm) if compliant.compliant(arm) else None  # eq. 2.3d: the encoders on the rotors
    x = (*sc.q0, 0.0, 0.0, 0.0) if gear is None else compliant.initial(sc.q0)
    y = measure(x if gear is None else _rotor(x))  # the reply to the previous command: one sample old
    ctrl.reset(y)
    log = np.empty((n + 1, 25))
    pattern = late_pattern(sc.late_replies, sc.seed, n + 1, sc.late_in_row)
    missed = [0, 0, 0]
    for i in range(n + 1):
        t = i * T
        try:
            ref = traj.at(t)
            fresh = pattern[i]
            missed = [0 if f else m + 1 for f, m in zip(fresh, missed, strict=True)]
            if all(fresh):
                tau = ctrl.step(y, ref)
            else:  # the daemon's cycle without every reply: predicted (8n) within predict_missing, else zero
                p = ctrl.predicted(y, fresh, max(missed))
                if p is None:
                    ctrl.skip(ref)
                    tau = (0.0, 0.0, 0.0)
                else:
                    tau = ctrl.step(p, ref)
            c = ctrl.last_contact
            if c is not None:
                contacts.append((t, c.joint, c.residual))
            d = tau_d(t)
            tau_in = (tau[0] + d[0], tau[1] + d[1], tau[2] + d[2])
            q, qd = x[0:3], x[3:6]  # the links' true state (logged: what the tracking figures judge)
            if gear is None:
                first = plant_accel(arm, x, tau_in, k_true)  # eq. 2.3a: the mode too (a joint may be stuck)
                qdd = first[1]
            else:  # the motors' torque on the rotors, the disturbance on the links (2.3d)
                on_links = _const(d)
                qdd = compliant.decide_modes(gear, x, tau, on_links)[1]
            D = _true_disturbance(k_nom, q, qd, qdd, tau)
            log[i] = (t, *q, *qd, *ref.q, *ref.qd, *tau, *ctrl.last_dhat, *D, *ctrl.last_s)
            if i == n:
                break
            if gear is None:
                y = measure(x)
                x = rk4_hold(arm, x, tau_in, h, sub, first=first, k=k_true)  # its first stage: the qdd logged
            else:
                y = measure(_rotor(x))
                x = compliant.hold(gear, x, tau, h, sub, on_links)
        except (ArithmeticError, ValueError) as exc:
            if isinstance(exc, ValueError) and "math domain" not in str(exc):
                raise
            log[i:] = math.nan  # the run diverged past floating point: the rest of it is NaN (unstable)
            log[i:, 0] = np.arange(i, n + 1) * T
            break

    return _split(log)


def _const(d: Vec3) -> Callable[[Vec3, Vec3], Vec3]:
    return lambda q, qd: d


def _rotor(x: Sequence[float]) -> tuple[float, ...]:
    """A compliant arm's state as its encoders see it: (theta, theta_d) (control/compliant.py)."""
    return (*x[6:9], *x[9:12])


def late_pattern(late: float, seed: int, n: int, in_row: int = 0) -> list[tuple[bool, bool, bool]]:
    """Per cycle, whether each joint's reply is on time: each a period late with probability ``late``
    (seeded; cycle 0, the reply to the state at rest, always on time), and with ``in_row`` > 0 never
    more than that many late in a row for one joint."""
    if not late:
        return [(True, True, True)] * n
    rng = random.Random(seed)
    out = [(True, True, True)]
    run = [0, 0, 0]
    for _ in range(n - 1):
        draw = (rng.random() >= late, rng.random() >= late, rng.random() >= late)  # (3 draws a cycle)
        fresh = tuple(f or (in_row > 0 and r >= in_row) for f, r in zip(draw, run, strict=True))
        run = [0 if f else r + 1 for f, r in zip(fresh, run, strict=True)]
        out.append(fresh)  # type: ignore[arg-type]
    return out  # type: ignore[return-value]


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
