"""``ndoctl identify friction``: constant-velocity sweeps of each joint on the arm the daemon drives (the
embedded simulated arm, ndo-simarm over vcan or a real arm), within the safety limits; a least-squares
fit of Coulomb and viscous friction; the config fragment printed and saved (docs/controller.md 5.6)."""

from __future__ import annotations

import argparse
import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.cli.output import _EXIT_FOR_CODE, EXIT_FAILED, EXIT_OK, EXIT_USAGE, _err, _out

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


def identify_friction(arm: Any, cfg: Any, args: argparse.Namespace) -> dict[str, Any]:
    from ndoarm.identify.friction import cruise_torque, fit, sweep
    from ndoarm.telemetry import COLUMNS

    col = {c: i for i, c in enumerate(COLUMNS)}
    st = arm.status()
    if st["state"] != "HOLD":
        raise RuntimeError(f"the daemon is {st['state']}: enable it (HOLD) before identifying")
    hold = tuple(float(j["q"]) for j in st["joints"])
    nominal = cfg.arm.scaled(cfg.controller.hbar)
    vlim = cfg.safety.velocity_limit
    ff = cfg.controller.friction_ff
    coulomb, viscous = list(ff.coulomb), list(ff.viscous)
    report: dict[str, Any] = {"joints": {}}
    for j in args.joint or (0, 1, 2):
        lo, hi = _band(hold[j], args.band / 2.0, cfg.safety.position_limits[j])
        speeds = [v for v in args.speeds if v <= SPEED_FRACTION * vlim[j]]
        if not speeds:
            raise ValueError(f"joint {j}: every speed is above {SPEED_FRACTION:g} x its velocity limit")
        h = []
        for v in speeds:
            sw = sweep(j, v, hold, lo, hi)
            name = f"identify-j{j}"
            arm.load(name, sw.t, sw.q, sw.qd, sw.qdd, replace=True)
            rows = _Rows(arm)
            arm.start(name)
            _until_done(arm, args.sweep_timeout, f"joint {j} at {v:g} rad/s")
            data = rows.done()
            arm.unload(name)
            q = data[:, [col["q1"], col["q2"], col["q3"]]]
            qd_ref = data[:, [col["qd_ref1"], col["qd_ref2"], col["qd_ref3"]]]
            tau = data[:, [col["tau1"], col["tau2"], col["tau3"]]]
            t = data[:, col["t"]]
            up = cruise_torque(t, q, qd_ref, tau, j, v, nominal)
            down = cruise_torque(t, q, qd_ref, tau, j, -v, nominal)
            h.append((up - down) / 2.0)
            if not args.json:
                _out(f"joint {j} at {v:5.2f} rad/s: friction {h[-1]:8.4f} N m ({rows.lost} rows lost)")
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


def run(path: Path, args: argparse.Namespace) -> int:
    import yaml

    from ndoarm.client import Arm
    from ndoarm.config import ConfigError
    from ndoarm.daemon.config import load_config
    from ndoarm.ipc import IpcError

    try:
        cfg = load_config(args.config)
        with Arm(path, timeout=args.timeout) as arm:
            rep = identify_friction(arm, cfg, args)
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
    out = Path(args.out or f"friction-{Path(str(args.config)).stem}.yaml")
    out.write_text("# ndoctl identify friction: merge into the daemon's config\n" + text)
    if args.json:
        _out(json.dumps({**rep, "saved": str(out)}))
    else:
        for j, r in rep["joints"].items():
            _out(
                f"joint {j}: coulomb {r['coulomb']:.4f} N m, viscous {r['viscous']:.4f} N m s/rad "
                f"(fit rms {r['fit_rms']:.2g} N m)"
            )
        _out("\n" + text + f"saved to {out}")
    return EXIT_OK
