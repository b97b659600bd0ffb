"""Trajectories the daemon stores, and the plans it builds from them (approach + trajectory), with the
work a request may cause bounded: waypoint rows, duration, samples and stored plans. Runs in the service
process (ndod) or the caller's thread (in-process use); never in the control loop."""

from __future__ import annotations

from typing import Any

import numpy as np

from ndoarm.control.model import ArmParams, Vec3
from ndoarm.daemon.errors import RequestError
from ndoarm.daemon.safety_config import SafetyConfig
from ndoarm.ipc import MAX_DURATION_S, MAX_WAYPOINTS  # the protocol's bounds (ipc/schema.py), one copy
from ndoarm.trajectory import (
    Sampled,
    TrajectoryError,
    Waypoints,
    at_rest,
    check_waypoints,
    sample_waypoints,
    validate,
    with_approach,
    with_stop,
)

MAX_PLANS = 16  # stored trajectories, the built-in paper one included (CHOSEN)
MAX_TOTAL_SAMPLES = 4_000_000  # all stored trajectories at the loop rate: ~290 MB of float64 (CHOSEN)


def check_name(name: str) -> str:
    if not (0 < len(name) <= 64 and name.replace("-", "_").isidentifier()):
        raise TrajectoryError(f"trajectory name {name[:70]!r}: use 1-64 letters, digits, - and _")
    return name


def _rows(v: Any, what: str, n: int | None) -> np.ndarray:
    if not isinstance(v, list):
        raise TrajectoryError(f"{what}: expected a list of [j1, j2, j3] rows, got {type(v).__name__}")
    if n is not None and len(v) != n:
        raise TrajectoryError(f"{what}: {len(v)} rows, but t has {n}")
    for r, row in enumerate(v):
        if not (isinstance(row, list) and len(row) == 3) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in row
        ):
            raise TrajectoryError(f"{what}: row {r + 1}: expected 3 numbers, got {str(row)[:60]}")
    return np.array(v, dtype=float).reshape(len(v), 3)


def waypoints_from_request(args: dict[str, Any]) -> Waypoints:
    """Waypoints sent over the socket ({t: [...], q: [[...]...], qd?, qdd?}), checked for shape and size
    before anything is computed from them."""
    args = {k: v for k, v in args.items() if k not in ("name", "replace")}
    t = args.get("t")
    if not isinstance(t, list) or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in t):
        raise TrajectoryError("t: expected a list of times in seconds")
    if len(t) > MAX_WAYPOINTS:
        raise TrajectoryError(f"{len(t)} waypoints: at most {MAX_WAYPOINTS} per trajectory")
    n = len(t)
    q = _rows(args.get("q"), "q", n)
    qd = _rows(args["qd"], "qd", n) if args.get("qd") is not None else None
    qdd = _rows(args["qdd"], "qdd", n) if args.get("qdd") is not None else None
    if qdd is not None and qd is None:
        raise TrajectoryError("qdd given without qd")
    return Waypoints(np.array(t, dtype=float), q, qd, qdd)


def waypoints_to_request(wp: Waypoints) -> dict[str, Any]:
    out: dict[str, Any] = {"t": wp.t.tolist(), "q": wp.q.tolist()}
    if wp.qd is not None:
        out["qd"] = wp.qd.tolist()
    if wp.qdd is not None:
        out["qdd"] = wp.qdd.tolist()
    return out


class TrajectoryStore:
    """``end``: what to do with a trajectory that ends moving: "stop" appends a smooth stop within the
    limits (trajectory.with_stop), "refuse" refuses it (config ``trajectories.end``)."""

    def __init__(self, safety: SafetyConfig, nominal: ArmParams, period: float, end: str = "stop") -> None:
        self.safety = safety
        self.nominal = nominal
        self.T = period
        self.end = end
        self.items: dict[str, Sampled] = {}

    def add(self, tr: Sampled) -> dict[str, Any]:
        if not at_rest(tr) and self.end == "refuse":
            v = [round(float(x), 4) for x in tr.qd[-1]]
            raise TrajectoryError(
                f"{tr.name}: ends moving (qd = {v} rad/s at t = {tr.duration:.3f} s); end it at rest, or let"
                " ndod append a stop (trajectories.end: stop)"
            )
        others = sum(t.n for name, t in self.items.items() if name != tr.name)
        if tr.name not in self.items and len(self.items) >= MAX_PLANS:
            raise RequestError("limit", f"{len(self.items)} trajectories stored: at most {MAX_PLANS}")
        validate(tr, self.safety, self.nominal)  # the trajectory as given, first
        duration, n0 = tr.duration, tr.n
        tr, stop_s = with_stop(tr, self.safety)
        if others + tr.n > MAX_TOTAL_SAMPLES:
            raise RequestError(
                "limit", f"{others + tr.n} samples stored with {tr.name!r}: at most {MAX_TOTAL_SAMPLES}"
            )
        if stop_s:  # then the stop appended to it
            tail = Sampled(tr.name, tr.period, tr.q[n0 - 1 :], tr.qd[n0 - 1 :], tr.qdd[n0 - 1 :])
            try:
                validate(tail, self.safety, self.nominal)
            except TrajectoryError as exc:
                raise TrajectoryError(
                    f"{exc} (time from the end, in the {stop_s:.3f} s stop appended because it ends"
                    " moving: end it at rest, nearer the limits' middle)"
                ) from None
        self.items = {**self.items, tr.name: tr}  # a new dict: readers of the old one are untouched
        return {"name": tr.name, "duration_s": duration, "samples": tr.n, "stop_appended_s": stop_s}

    def load(self, name: str, wp: Waypoints, replace: bool = True) -> dict[str, Any]:
        """Check, bound, interpolate, pre-sample and validate waypoints; store them under ``name``
        (an existing name only with ``replace``). Raises TrajectoryError naming the row / time and joint,
        RequestError for a bound or a name in use."""
        check_name(name)
        if name in self.items and not replace:
            raise RequestError(
                "exists",
                f"a trajectory {name!r} is already loaded: load it with --replace, or --name another",
            )
        check_waypoints(wp, name)
        span = float(wp.t[-1] - wp.t[0])
        if span > MAX_DURATION_S:
            raise RequestError("limit", f"{name}: lasts {span:g} s, at most {MAX_DURATION_S:g} s")
        tr = sample_waypoints(name, wp, self.T)
        try:
            return self.add(tr)
        except TrajectoryError as exc:
            if exc.t is None or exc.t > tr.duration:  # not a sample of the file's own part
                raise
            row = max(1, int(np.searchsorted(wp.t - wp.t[0], exc.t, side="right")))  # at or before t
            where = (
                f"between waypoint rows {row} and {row + 1}" if row < len(wp.t) else f"at waypoint row {row}"
            )
            raise TrajectoryError(f"{exc} ({where})", t=exc.t) from None

    def get(self, name: str) -> Sampled:
        tr = self.items.get(name)
        if tr is None:
            raise RequestError(
                "unknown_trajectory", f"no trajectory named {name!r}; loaded: {', '.join(sorted(self.items))}"
            )
        return tr

    def plan(self, name: str, from_q: Vec3) -> tuple[Sampled, int]:
        """The approach from ``from_q`` followed by the trajectory, validated against the envelope from
        rest at ``from_q``: (plan, approach samples). Errors name times in the user's file (the
        approach's length taken off) or say they are in the approach move."""
        where = f"approach from {[round(x, 4) for x in from_q]}"
        try:
            plan, n = with_approach(self.get(name), from_q, self.safety)
        except TrajectoryError as exc:
            raise RequestError("invalid_trajectory", f"{where}: {exc}") from None
        try:
            validate(plan, self.safety, self.nominal, start=from_q)
        except TrajectoryError as exc:
            msg = str(exc)
            if exc.t is not None:
                a = n * self.T
                at = f"t={exc.t:.3f} s"
                if exc.t >= a:
                    msg = msg.replace(at, f"t={exc.t - a:.3f} s in the file", 1)
                else:
                    msg = msg.replace(at, f"t={exc.t:.3f} s into the {a:.3f} s approach move", 1)
            raise RequestError("invalid_trajectory", f"{where}: {msg}") from None
        return plan, n

    def unload(self, name: str) -> dict[str, Any]:
        """Forget a stored trajectory (a plan the loop is running has its own copy and runs on)."""
        self.get(name)
        self.items = {k: v for k, v in self.items.items() if k != name}
        return {"unloaded": name}

    def listing(self) -> list[dict[str, Any]]:
        return [{"name": t.name, "duration_s": t.duration, "samples": t.n} for t in self.items.values()]
