"""ndoctl's homing verbs: ``home`` (with progress while the daemon moves joints to their stops),
``zero`` (the arm held at a known pose) and ``clear-faults`` (then the replies re-checked)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from ndoarm.cli.output import EXIT_FAILED, EXIT_OK, _out

POLL_S = 0.25  # how often home / clear-faults look at the status (CHOSEN)
CLEAR_CHECK_S = 1.0  # clear-faults: how long the faults may take to go


def _status(c: Any) -> dict[str, Any]:
    return c.call("status")


def _homing_table(joints: list[dict[str, Any]]) -> None:
    _out(f"{'joint':<10} {'method':<9} {'homed':<6} {'by':<9} {'offset (rad)':>12}  at")
    for j in joints:
        _out(
            f"{j['name']:<10} {j['homing_method']:<9} {'yes' if j['homing_homed'] else 'NO':<6} "
            f"{j['homing_by'] or '-':<9} {j['homing_offset']:>12.5f}  {j['homing_at'] or '-'}"
        )


def home(c: Any, args: argparse.Namespace) -> int:
    joints = sorted(set(args.joint)) if args.joint else None
    res = c.call("home", **({"joints": joints} if joints else {}))
    st = _status(c)
    seen = None
    t_end = time.monotonic() + args.home_timeout
    while st["state"] == "HOMING" and time.monotonic() < t_end:
        s = st["homing"]["seeking"]
        now = (s["joint"], s["phase"]) if s else None
        if now != seen and now is not None and not args.json:
            j = st["joints"][now[0]]
            _out(f"homing {j['name']}: {'moving to its stop' if now[1] == 'seek' else 'backing off'}")
        seen = now
        time.sleep(POLL_S)
        st = _status(c)
    ok = st["state"] in ("IDLE", "HOLD") and all(
        st["joints"][i]["homing_homed"] for i in (joints or [0, 1, 2])
    )
    if args.json:
        _out(json.dumps({"ok": ok, "result": {"started": res, "state": st["state"], "fault": st["fault"],
                                              "joints": st["joints"]}}))  # fmt: skip
    else:
        _homing_table(st["joints"])
        _out(f"state {st['state']}" + (f" ({st['fault']})" if st["fault"] else ""))
    return EXIT_OK if ok else EXIT_FAILED


def zero(c: Any, args: argparse.Namespace) -> int:
    extra = {} if args.pose is None else {"pose": float(args.pose)}
    res = c.call("zero", joint=args.joint, frame=args.frame, **extra)
    if args.json:
        _out(json.dumps({"ok": True, "result": res}))
    else:
        how = "the motor's set-zero frame" if args.frame else "a stored offset"
        _out(f"joint {res['joint']} is now at {res['pose']:+.5f} rad ({how}, offset {res['offset']:+.5f})")
    return EXIT_OK


def clear_faults(c: Any, args: argparse.Namespace) -> int:
    res = c.call("clear_faults")
    sent = res["sent"]
    t_end = time.monotonic() + CLEAR_CHECK_S
    st = _status(c)
    while any(st["joints"][i]["fault"] for i in sent) and time.monotonic() < t_end:
        time.sleep(0.05)
        st = _status(c)
    left = {st["joints"][i]["name"]: st["joints"][i]["fault_name"] for i in sent if st["joints"][i]["fault"]}
    if args.json:
        _out(
            json.dumps(
                {"ok": not left, "result": {"sent": sent, "still_faulted": left, "state": st["state"]}}
            )
        )
    elif not sent:
        _out("no joint reports a fault")
    else:
        _out(f"clear sent to joints {sent}: " + (f"STILL faulted: {left}" if left else "cleared"))
        if st["state"] == "FAULT" and not left:
            _out("the daemon is still in FAULT: ndoctl reset")
    return EXIT_FAILED if left else EXIT_OK


def _watch(arm: Any, args: argparse.Namespace) -> int:
    from ndoarm.cli.watch import watch

    return watch(arm, args)


VERBS = {"home": home, "zero": zero, "clear-faults": clear_faults, "watch": _watch}


def run(verb: str, path: Path, args: argparse.Namespace) -> int:
    from ndoarm.client import Arm

    with Arm(path, timeout=args.timeout) as arm:
        return VERBS[verb](arm, args)
