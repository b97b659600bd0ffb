"""``ndoctl identify friction|ripple``: constant-velocity sweeps of each joint on the arm the daemon
drives (the embedded simulated arm, ndo-simarm over vcan or a real arm), within the safety limits; a
least-squares fit of Coulomb and viscous friction (friction) or of the motors' torque ripple (ripple:
the start of the feed-forward 8m); the config fragment printed and saved (docs/controller.md 5.6)."""

from __future__ import annotations

import argparse
import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.cli.output import _EXIT_FOR_CODE, EXIT_FAILED, EXIT_OK, EXIT_USAGE, _err, _out

FRICTION_SPEEDS = [0.1, 0.2, 0.4, 0.6]  # rad/s, CHOSEN: identify friction's default speeds
RIPPLE_HZ = 2.0  # CHOSEN: identify ripple's default speed passes the ripple at this frequency
RIPPLE_MAX_HZ = 3.5  # CHOSEN: and no faster (at 6 Hz the fit read 0.118 for 0.1 N m, at 12 Hz 0.165)
BAND_MARGIN = 0.1  # rad, CHOSEN: the sweep band stays this far inside the position limits
SPEED_FRACTION = 0.8  # CHOSEN: speeds at most this fraction of the velocity limit


def _band(center: float, half: float, limits: tuple[float, float]) -> tuple[float, float]:
    """The band of width 2 half around ``center``, shifted (then clipped) to stay BAND_MARGIN inside the
    position limits."""
    a, b = limits[0] + BAND_MARGIN, limits[1] - BAND_MARGIN
    lo = min(max(center - half, a), b - 2.0 * half)
    return max(lo, a), min(lo + 2.0 * half, b)


class _Rows:
    """Telemetry rows collected on a thread of ndoctl's own while a sweep runs."""

    def __init__(self, arm: Any) -> None:
        self.arm, self.batches, self.lost = arm, [], 0
        self.stop = threading.Event()
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        self.ready.wait(5.0)

    def _run(self) -> None:
        for rows, lost in self.arm.telemetry_batches():
            self.ready.set()
            self.batches.append(rows)
            self.lost += lost
            if self.stop.is_set():
                return

    def done(self) -> np.ndarray:
        self.stop.set()
        self.thread.join(5.0)
        return np.concatenate(self.batches) if self.batches else np.empty((0, 1))


def _until_done(arm: Any, timeout: float, what: str) -> None:
    """Wait for the sweep to end in HOLD; a FAULT (or any other state) ends the identification at once."""
    t_end = time.monotonic() + timeout
    while True:
        st = arm.status()
        if st["state"] == "HOLD":
            return
        if st["state"] not in ("RUNNING", "STOPPING"):
            raise RuntimeError(f"the sweep of {what} ended in {st['state']}: {st['fault'] or 'stopped'}")
        if time.monotonic() > t_end:
            raise RuntimeError(f"the sweep of {what} took more than {timeout:g} s")
        time.sleep(0.05)


def _held(arm: Any) -> tuple[float, float, float]:
    st = arm.status()
    if st["state"] != "HOLD":
        raise RuntimeError(f"the daemon is {st['state']}: enable it (HOLD) before identifying")
    q = [float(j["q"]) for j in st["joints"]]
    return (q[0], q[1], q[2])


def _speeds(
    args: argparse.Namespace, cfg: Any, j: int, default: list[float] = FRICTION_SPEEDS
) -> list[float]:
    vlim = cfg.safety.velocity_limit
    speeds = [v for v in (args.speeds or default) if v <= SPEED_FRACTION * vlim[j]]
    if not speeds:
        raise ValueError(f"joint {j}: every speed is above {SPEED_FRACTION:g} x its velocity limit")
    return speeds


def _run_sweep(arm: Any, sw: Any, timeout: float) -> tuple[dict[str, np.ndarray], int]:
    """Load and run one sweep plan in the daemon; its telemetry as columns, and the rows lost."""
    from ndoarm.telemetry import COLUMNS

    name = f"identify-j{sw.joint}"
    arm.load(name, sw.t, sw.q, sw.qd, sw.qdd, replace=True)
    rows = _Rows(arm)
    arm.start(name)
    try:
        _until_done(arm, timeout, f"joint {sw.joint} at {sw.speed:g} rad/s")
    finally:
        data = rows.done()
    arm.unload(name)
    cols = {c: data[:, i] for i, c in enumerate(COLUMNS)} if data.shape[1] == len(COLUMNS) else {}
    if not cols:
        raise RuntimeError(f"no telemetry from the sweep of joint {sw.joint}")
    three = {k: np.stack([cols[f"{k}{i}"] for i in (1, 2, 3)], axis=1) for k in ("q", "qd_ref", "tau")}
    return {"t": cols["t"], **three}, rows.lost


def identify_friction(arm: Any, cfg: Any, args: argparse.Namespace) -> dict[str, Any]:
    from ndoarm.identify.friction import cruise_torque, fit, sweep

    hold = _held(arm)
    nominal = cfg.arm.scaled(cfg.controller.hbar)
    ff = cfg.controller.friction_ff
    coulomb, viscous = list(ff.coulomb), list(ff.viscous)
    report: dict[str, Any] = {"joints": {}}
    for j in args.joint or (0, 1, 2):
        lo, hi = _band(hold[j], args.band / 2.0, cfg.safety.position_limits[j])
        speeds = _speeds(args, cfg, j)
        h = []
        for v in speeds:
            d, lost = _run_sweep(arm, sweep(j, v, hold, lo, hi), args.sweep_timeout)
            up = cruise_torque(d["t"], d["q"], d["qd_ref"], d["tau"], j, v, nominal)
            down = cruise_torque(d["t"], d["q"], d["qd_ref"], d["tau"], j, -v, nominal)
            h.append((up - down) / 2.0)
            if not args.json:
                _out(f"joint {j} at {v:5.2f} rad/s: friction {h[-1]:8.4f} N m ({lost} rows lost)")
        fc, fv, rms = fit(speeds, h)
        coulomb[j], viscous[j] = max(0.0, fc), max(0.0, fv)
        report["joints"][str(j)] = {
            "band": [lo, hi],
            "speeds": speeds,
            "friction": h,
            "coulomb": fc,
            "viscous": fv,
            "fit_rms": rms,
        }
    report["fragment"] = {
        "controller": {
            "friction_ff": {
                "coulomb": [round(x, 5) for x in coulomb],
                "viscous": [round(x, 5) for x in viscous],
            }
        }
    }
    return report


def identify_ripple(arm: Any, cfg: Any, args: argparse.Namespace) -> dict[str, Any]:
    """Slow sweeps of each joint; the ripple at its periods per revolution (identify/ripple.py)."""
    from ndoarm.identify.friction import SETTLE_S, cruise_rows, gravity_less, sweep
    from ndoarm.identify.ripple import fit_ripple

    hold = _held(arm)
    nominal = cfg.arm.scaled(cfg.controller.hbar)
    rf = cfg.controller.ripple_ff
    if args.cycles is not None and len(args.cycles) != 3:
        raise ValueError(f"--cycles takes 3 numbers, one per joint, got {len(args.cycles)}")
    cycles = list(args.cycles or [j.motor.pole_pairs * j.motor.gear_ratio * j.gear_ratio for j in cfg.joints])
    a, b, top = list(rf.start_sin), list(rf.start_cos), list(rf.max_amplitude)
    report: dict[str, Any] = {"joints": {}}
    for j in args.joint or (0, 1, 2):
        if cycles[j] <= 0.0:
            raise ValueError(f"joint {j}: its motor has no pole pairs in the motor table: give --cycles")
        lo, hi = _band(hold[j], args.band / 2.0, cfg.safety.position_limits[j])
        v_top = 2.0 * math.pi * RIPPLE_MAX_HZ / cycles[j]  # the loop follows the ripple up to this speed
        speeds = [v for v in _speeds(args, cfg, j, [2.0 * math.pi * RIPPLE_HZ / cycles[j]]) if v <= v_top]
        if not speeds:
            raise ValueError(
                f"joint {j}: at every speed the ripple passes faster than {RIPPLE_MAX_HZ:g} Hz (at most"
                f" {v_top:.3g} rad/s at {cycles[j]:g} periods a revolution)"
            )
        qs, vs, ys = [], [], []
        for v in speeds:
            d, lost = _run_sweep(arm, sweep(j, v, hold, lo, hi), args.sweep_timeout)
            y = gravity_less(d["tau"], d["q"], j, nominal)
            for sv in (v, -v):
                m = cruise_rows(d["t"], d["qd_ref"], j, sv, SETTLE_S)
                qs.append(d["q"][m, j])
                vs.append(d["qd_ref"][m, j])
                ys.append(y[m])
            if not args.json:
                _out(f"joint {j} at {v:5.2f} rad/s: {sum(x.size for x in qs)} rows ({lost} lost)")
        aj, bj, rms = fit_ripple(np.concatenate(qs), np.concatenate(vs), np.concatenate(ys), cycles[j])
        a[j], b[j] = aj, bj
        top[j] = max(top[j], RIPPLE_BOUND_FACTOR * float(np.hypot(aj, bj)))
        amp = float(np.hypot(aj, bj))
        report["joints"][str(j)] = {
            "band": [lo, hi], "cycles": cycles[j], "amplitude": amp, "sin": aj, "cos": bj, "fit_rms": rms
        }  # fmt: skip
    report["fragment"] = {
        "controller": {
            "observer": {"kind": "momentum"},  # 8m learns from the momentum observer
            "ripple_ff": {
                "enabled": True,
                "cycles": [round(x, 6) for x in cycles],
                "max_amplitude": [round(x, 5) for x in top],
                "start_sin": [round(x, 5) for x in a],
                "start_cos": [round(x, 5) for x in b],
            },
        }
    }
    return report


IDENTIFY = {"friction": identify_friction, "ripple": identify_ripple}
RIPPLE_BOUND_FACTOR = 2.0  # CHOSEN: the fragment's max_amplitude, twice the ripple identified


def run(path: Path, args: argparse.Namespace) -> int:
    import yaml

    from ndoarm.client import Arm
    from ndoarm.config import ConfigError
    from ndoarm.daemon.config import load_config
    from ndoarm.ipc import IpcError

    try:
        cfg = load_config(args.config)
        with Arm(path, timeout=args.timeout) as arm:
            rep = IDENTIFY[args.what](arm, cfg, args)
    except (ConfigError, ValueError) as exc:
        _err(f"ndoctl identify: {exc}")
        return EXIT_USAGE
    except RuntimeError as exc:
        _err(f"ndoctl identify: {exc}")
        return EXIT_FAILED
    except IpcError as exc:  # ArmError too: the daemon refused, or is not there
        _err(f"ndoctl identify: {exc.message} [{exc.code}]")
        return _EXIT_FOR_CODE.get(exc.code, EXIT_FAILED)
    text = yaml.safe_dump(rep["fragment"], default_flow_style=None, sort_keys=False)
    out = Path(args.out or f"{args.what}-{Path(str(args.config)).stem}.yaml")
    out.write_text(f"# ndoctl identify {args.what}: merge into the daemon's config\n" + text)
    if args.json:
        _out(json.dumps({**rep, "saved": str(out)}))
    else:
        for j, r in rep["joints"].items():
            _out(f"joint {j}: " + _summary(args.what, r))
        _out("\n" + text + f"saved to {out}")
    return EXIT_OK


def _summary(what: str, r: dict[str, Any]) -> str:
    if what == "ripple":
        return (
            f"ripple {r['amplitude']:.4f} N m at {r['cycles']:g} per revolution (rms {r['fit_rms']:.2g} N m)"
        )
    return (
        f"coulomb {r['coulomb']:.4f} N m, viscous {r['viscous']:.4f} N m s/rad "
        f"(fit rms {r['fit_rms']:.2g} N m)"
    )
