"""ndoctl watch: a live terminal view of the daemon (rich's Live display: works in any terminal, over
SSH too), refreshed at 10 Hz by default: state, per joint q, q_ref, e (q against the reference of the
instant q measured, q_ref_meas), tau, D-hat, reply age, fault and temperature; loop lateness and compute
p99, overruns, the bus. Ctrl-C (or --duration) ends it cleanly. It only reads status and stats, the
snapshots the daemon keeps anyway: watching costs the loop nothing."""

from __future__ import annotations

import argparse
import math
import time
from typing import Any

from ndoarm.cli.output import EXIT_OK, _out

STATS_EVERY_S = 0.5  # stats (percentiles over the loop's window) change slowly (CHOSEN)


def _num(x: Any, fmt: str) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, fmt)


# the states whose torque tracks no reference: the last one is not shown against the arm as an error
UNTRACKED = ("IDLE", "FAULT")


def render(st: dict[str, Any], stats: dict[str, Any] | None) -> Any:
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    state = st["state"]
    style = {"FAULT": "bold white on red", "RUNNING": "bold green", "HOMING": "bold yellow"}.get(
        state, "bold"
    )
    head = Text.assemble(
        ("state ", ""),
        (f" {state} ", style),
        (f"  {st['fault']}" if st["fault"] else "", "red"),
        f"   t {st['t']:.3f} s   {st['pacing']} pacing   {st['controller']}",
        f"   trajectory {st['trajectory']}" if st["trajectory"] else "",
    )
    hm = st.get("homing", {})
    tab = Table(box=None, pad_edge=False, header_style="bold")
    for col in ("joint", "q", "q_ref", "e (mrad)", "tau (N m)", "D-hat", "age", "homed", "fault", "temp"):
        tab.add_column(col, justify="left" if col in ("joint", "fault", "homed") else "right")
    tracking = state not in UNTRACKED
    for j in st["joints"]:
        q, qr = j.get("q"), j.get("q_ref") if tracking else None
        qm = j.get("q_ref_meas", qr) if tracking else None  # q's instant's (an older ndod: this cycle's)
        e = (q - qm) * 1e3 if isinstance(q, float) and isinstance(qm, float) else None
        tab.add_row(
            j["name"],
            _num(q, "+.4f"),
            _num(qr, "+.4f"),
            _num(e, "+.2f"),
            _num(j.get("tau"), "+.3f"),
            _num(j.get("dhat"), "+.3f"),
            _num(j.get("reply_age_cycles"), "d"),
            "yes" if j.get("homing_homed") else Text("NO", "yellow"),
            Text(j["fault_name"], "red") if j.get("fault") else "",
            Text(_num(j.get("temperature"), ".0f"), "yellow" if j.get("temperature_warning") else ""),
        )
    bus = st.get("bus", {})
    lines = [head, tab]
    if stats:
        la, co = stats["lateness"], stats["compute"]
        late = "-" if st["pacing"] == "replies" else _num(la.get("p99_us"), ".0f") + " us"
        lines.append(
            Text(
                f"lateness p99 {late}   compute p99 {_num(co.get('p99_us'), '.0f')} us"
                f"   overruns {stats['overruns']}   cycles {stats['cycles']}"
            )
        )
    bus_style = "" if bus.get("state", "error-active") == "error-active" else "bold red"
    lines.append(
        Text.assemble(
            ("bus ", ""),
            (f"{bus.get('state', '?')}", bus_style),
            f" ({bus.get('channel', '')})   error frames {bus.get('error_frames', 0)}"
            f"   tx overflows {bus.get('tx_overflows', 0)}",
        )
    )
    if hm and not hm.get("all_homed"):
        lines.append(Text("NOT HOMED: ndoctl home", "yellow"))
    for m in st.get("rt", {}).get("missing", []):
        lines.append(Text(f"real time NOT granted: {m}", "red"))
    return Group(*lines)


def watch(arm: Any, args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.live import Live

    rate = min(max(args.rate, 1.0), 20.0)
    t_end = None if args.duration is None else time.monotonic() + args.duration
    if args.json:  # a JSON line of status per refresh, for scripts
        import json

        try:
            while t_end is None or time.monotonic() < t_end:
                _out(json.dumps({"ok": True, "result": arm.status()}))
                time.sleep(1.0 / rate)
        except KeyboardInterrupt:
            pass
        return EXIT_OK
    console = Console()
    st, stats, t_stats = arm.status(), None, -1e9
    try:
        with Live(render(st, stats), console=console, refresh_per_second=rate, auto_refresh=False) as live:
            while t_end is None or time.monotonic() < t_end:
                time.sleep(1.0 / rate)
                st = arm.status()
                if time.monotonic() - t_stats >= STATS_EVERY_S:
                    stats, t_stats = arm.stats(), time.monotonic()
                live.update(render(st, stats), refresh=True)
    except KeyboardInterrupt:
        pass
    return EXIT_OK
