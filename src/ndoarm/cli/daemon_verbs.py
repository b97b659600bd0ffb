"""ndoctl's daemon verbs: find the socket, read trajectory files as the user, call the daemon (or run the
client-side recorder), print the answer as a table or JSON."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from ndoarm.cli.output import _EXIT_FOR_CODE, EXIT_FAILED, EXIT_OK, EXIT_USAGE, _err, _f, _out


def _socket_path(args: argparse.Namespace) -> Path:
    if args.socket:
        return Path(args.socket)
    if os.environ.get("NDOD_SOCKET"):
        return Path(os.environ["NDOD_SOCKET"])
    from ndoarm.ipc.settings import config_socket

    return config_socket(args.config, args.bus)


def _human(verb: str, res: Any, args: argparse.Namespace) -> None:
    if verb == "status":
        bus = res.get("bus", {}).get("state", "error-active")
        _out(
            f"state {res['state']}" + (f" ({res['fault']})" if res["fault"] else "")
            + f"   t {res['t']:.3f} s   pacing {res['pacing']}   controller {res['controller']}"
            + (f"   trajectory {res['trajectory']}" if res["trajectory"] else "")
            + (f"   BUS {bus}" if bus != "error-active" else "")
            + (f"   recording streams {res['recording_streams']}" if res.get("recording_streams") else "")
        )  # fmt: skip
        for m in res.get("rt", {}).get("missing", []):
            _out(f"real time NOT granted: {m}")
        hm = res.get("homing", {})
        if hm and not hm.get("all_homed"):
            _out("NOT HOMED: enable is refused until every joint is homed (ndoctl home / ndoctl zero)")
        for e in hm.get("events", [])[-3:]:
            _out(f"homing: {e}")
        heads = (
            f"{'q (rad)':>10} {'qd (rad/s)':>11} {'tau (N m)':>10} {'age':>5} {'fault':>6} {'temp':>6}"
            f" {'homed':>6}"
        )
        _out(f"{'joint':<10} {heads}")
        for j in res["joints"]:
            _out(
                f"{j['name']:<10} {_f(j['q'], '10.4f')} {_f(j['qd'], '11.4f')} {_f(j['tau'], '10.3f')} "
                f"{_f(j['reply_age_cycles'], '5d')} {j['fault']:>#6x} {_f(j['temperature'], '6.0f')}"
                f" {('yes' if j.get('homing_homed') else 'NO'):>6}"
                + (f"  {j['fault_name']}" if j.get("fault") else "")
                + ("  (warm)" if j.get("temperature_warning") else "")
            )
    elif verb == "list":
        _out(f"{'trajectory':<20} {'duration (s)':>12} {'samples':>9}")
        for t in res:
            _out(f"{t['name']:<20} {t['duration_s']:>12.3f} {t['samples']:>9d}")
    elif verb == "stats":
        la, co = res["lateness"], res["compute"]
        rate = f"   rate {res['achieved_rate_hz']:.1f} Hz" if res.get("achieved_rate_hz") else ""
        _out(f"cycles {res['cycles']}   overruns {res['overruns']}   skipped {res['skipped_cycles']}{rate}")
        if res.get("pacing") == "replies":
            _out(
                "(replies pacing: cycles wait for the motors' replies, there are no deadlines to be late for)"
            )
        _out(f"{'':<10} {'median us':>10} {'p99 us':>10} {'p99.9 us':>10} {'max us':>10}")
        rows = [("lateness", la), ("compute", co)]
        if (res.get("arm") or {}).get("max_us"):  # the embedded simulated arm: its time, not ndod's
            rows.append(("sim arm", res["arm"]))
        for name, x in rows:
            _out(
                f"{name:<10} {_f(x['median_us'], '10.1f')} {_f(x['p99_us'], '10.1f')} "
                f"{_f(x['p999_us'], '10.1f')} {_f(x['max_us'], '10.1f')}"
            )
        _out(f"clamped (safety / codec): {res['clamped']['safety']} / {res['clamped']['codec']}")
        rej = {k: v for k, v in res["rejected_frames"].items() if v}
        _out(f"rejected frames: {rej or 'none'}   motor fault replies: {res['motor_fault_replies']}")
        _out(f"faults: {res['faults']}   bus: {res['bus']}")
        ff = res.get("friction_ff") or {}
        if ff.get("coulomb") is not None:
            c = " / ".join(f"{x:.4g}" for x in ff["coulomb"])
            _out(f"friction feed-forward: Coulomb {c} N m, {ff['adaptations']} adaptations at reversals")
    elif verb == "load":
        stop = res.get("stop_appended_s") or 0.0
        note = f" (it ended moving: {stop:.3f} s of stop to rest appended)" if stop else ""
        n = res["samples"]
        _out(f"loaded {res['name']}: {res['duration_s']:.3f} s, {n} samples at the loop rate{note}")
    elif verb == "unload":
        _out(f"unloaded {res['unloaded']}")
    elif verb == "gains" and "gains" in res:
        _out(f"controller {res['controller']}")
        from ndoarm.config import flatten

        for k, v in flatten(res["gains"]).items():
            _out(f"  {k:<24} {v}")
    elif verb == "gains":
        for k, (old, new) in res["changed"].items():
            _out(f"{k}: {old} -> {new}")
        ev = res.get("observer_eigenvalues") or {}
        if ev:
            _out(
                f"observer eigenvalues {ev['min_per_s']:.1f}..{ev['max_per_s']:.1f} 1/s"
                f" (lambda T {ev['max_lambda_T']:.3f})"
            )
        _out(
            "nothing changed"
            if not res["changed"]
            else "applied" + (f"; saved to {res['saved']}" if res["saved"] else " (not saved: --save)")
        )
    elif verb == "record_start":
        _out(f"recording to {res['path']}")
    elif verb in ("record_stop", "record_run"):
        _out(f"wrote {res['rows']} rows to {res['path']}" + (f" (lost {res['lost']})" if res["lost"] else ""))
    else:
        extra = {k: v for k, v in res.items() if k != "state"} if isinstance(res, dict) else {}
        _out(
            f"state {res.get('state', '?')}"
            + ("   " + "   ".join(f"{k} {v}" for k, v in extra.items()) if extra else "")
        )


def _gain_args(args: argparse.Namespace) -> dict[str, Any]:
    from ndoarm.ipc import IpcError

    if args.action == "show":
        if args.assignments or args.save:
            raise IpcError("bad_argument", "gains show takes no KEY=VALUE and no --save")
        return {}
    if not args.assignments:
        raise IpcError("bad_argument", "gains set: needs KEY=VALUE ... (e.g. reaching.k2=[0.6,0.6,0.3])")
    out: dict[str, str] = {}
    for a in args.assignments:
        key, eq, value = a.partition("=")
        if not eq or not key or not value:
            raise IpcError("bad_argument", f"gains set: {a!r} is not KEY=VALUE")
        out[key.strip()] = value.strip()
    return {"set": out, **({"save": True} if args.save else {})}


def _read_trajectory(p: Path) -> Any:
    """Read a waypoint file as the user running ndoctl (ndod opens no path a client names). A CSV with
    more rows than the daemon takes is refused, naming the bound, before it is parsed."""
    from ndoarm.errors import TrajectoryError
    from ndoarm.ipc import MAX_WAYPOINTS, IpcError
    from ndoarm.trajectory import load_waypoints

    if p.exists() and not p.is_file():
        raise TrajectoryError(f"{p}: not a regular file")
    if p.suffix not in (".yaml", ".yml") and p.is_file():
        lines = 0
        try:
            with p.open("rb") as f:  # newlines only, and no further than the bound
                while (chunk := f.read(1 << 20)) and lines <= MAX_WAYPOINTS + 1:
                    lines += chunk.count(b"\n")
        except OSError:
            pass  # load_waypoints says why it cannot be read
        if lines - 1 > MAX_WAYPOINTS:  # the header, and a last row without its newline
            raise IpcError(
                "limit",
                f"{p}: more than {MAX_WAYPOINTS} waypoint rows: at most {MAX_WAYPOINTS} per trajectory",
            )
    return load_waypoints(p)


def _record(verb: str, args: argparse.Namespace, path: Path) -> Any:
    from ndoarm.cli.record import run_foreground, start_background, stop_background
    from ndoarm.ipc import IpcError

    if args.action == "stop":
        if args.file:
            raise IpcError("bad_argument", "record stop takes no FILE")
        return stop_background(path)
    if not args.file:
        raise IpcError("bad_argument", f"record {args.action}: needs FILE")
    out = Path(args.file).resolve()
    if args.ros2 and out.suffix != ".mcap":
        raise IpcError("bad_argument", f"record --ros2: {out.name} is not a .mcap file")
    if args.action == "start":
        return start_background(path, out, args.ros2)
    done = Path(args.done) if args.done else None
    return run_foreground(path, out, args.duration, done, args.ros2)


def _cmd_daemon(args: argparse.Namespace) -> int:
    from ndoarm.client import Arm
    from ndoarm.config import ConfigError
    from ndoarm.errors import TrajectoryError
    from ndoarm.ipc import IpcError

    verb = args.verb
    call_args: dict[str, Any] = {}
    wp = None
    try:
        if verb == "start" and args.trajectory:
            call_args["trajectory"] = args.trajectory
        elif verb == "load":
            wp = _read_trajectory(Path(args.file))
        elif verb == "unload":
            call_args = {"name": args.name}
        elif verb == "gains":
            call_args = _gain_args(args)
        path = _socket_path(args)
        if verb == "identify":
            from ndoarm.cli.identify import run as identify

            return identify(path, args)
        if verb in ("home", "zero", "clear-faults", "watch"):
            from ndoarm.cli.homing import run

            return run(verb, path, args)
        if verb == "record":
            verb = f"record_{args.action}"
            res = _record(verb, args, path)
        else:
            # a long trajectory takes the service process seconds to sample and validate: wait for it
            timeout = max(args.timeout, 120.0) if verb == "load" else args.timeout
            if wp is not None:  # Arm.load checks the bounds before it connects (ArmError "limit")
                arm = Arm(path, timeout=timeout)
                try:
                    name = args.name or Path(args.file).stem
                    res = arm.load(name, wp.t, wp.q, wp.qd, wp.qdd, replace=args.replace)
                finally:
                    arm.close()
            else:
                with Arm(path, timeout=timeout) as arm:
                    res = arm.call(verb, **call_args)
    except TrajectoryError as exc:
        if args.json:
            _out(json.dumps({"ok": False, "error": {"code": "invalid_trajectory", "message": str(exc)}}))
        else:
            _err(f"ndoctl {args.verb}: {exc}")
        return EXIT_USAGE
    except ConfigError as exc:
        _err(f"ndoctl {args.verb}: config error: {exc}")
        return EXIT_USAGE
    except IpcError as exc:
        code = _EXIT_FOR_CODE.get(exc.code, EXIT_FAILED)
        if args.json:
            _out(json.dumps({"ok": False, "error": {"code": exc.code, "message": exc.message}}))
        else:
            _err(f"ndoctl {args.verb}: {exc.message} [{exc.code}]")
        return code
    if args.json:
        _out(json.dumps({"ok": True, "result": res}))
    else:
        _human(verb, res, args)
    return EXIT_OK
