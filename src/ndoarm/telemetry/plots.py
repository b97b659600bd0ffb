"""The plots of a recording (matplotlib, Agg backend): tracking, error, torque and D-hat per joint (by
name) with the daemon's phases shaded, and the timing histograms against the 1 ms budget. The error is
each reply against the reference of the instant it measured (q - q_ref_meas, telemetry/ring.py); with a
simulated arm's ground truth, the true angle against the reference beside it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.telemetry.files import load_recording, load_truth, true_angle_at

JOINT_NAMES = ("yaw", "shoulder", "elbow")  # the arm's (configs/platform.yaml)
PHASES = {  # state value -> (name, colour): daemon/safety.py State
    1: ("HOLD", "#dddddd"),
    2: ("RUNNING", "#d8ecd8"),
    3: ("STOPPING", "#f3e3c3"),
    4: ("FAULT", "#f3c3c3"),
    5: ("HOMING", "#e3d8f0"),
    6: ("STREAMING", "#d0e4f4"),
}
BUDGET_US = 1000.0  # one period at 1 kHz


def _spans(t: np.ndarray, state: np.ndarray) -> list[tuple[float, float, int]]:
    """(start, end, state) of each run of one state."""
    if t.size == 0:
        return []
    cut = np.nonzero(np.diff(state))[0]
    starts = np.concatenate([[0], cut + 1])
    ends = np.concatenate([cut, [len(t) - 1]])
    return [(float(t[a]), float(t[b]), int(state[a])) for a, b in zip(starts, ends, strict=True)]


def plot_recording(
    path: str | Path,
    out_dir: str | Path,
    joint_names: tuple[str, str, str] = JOINT_NAMES,
    truth: str | Path | None = None,
) -> list[Path]:
    """PNGs of a recording: tracking, error, torque, disturbance estimate, timing histograms. ``truth``: a
    simulated arm's ground truth CSV; error.png then shows q_true - q_ref too."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    d = load_recording(path)
    q_true = None if truth is None else true_angle_at(load_truth(truth), d["t"])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = d["t"]
    spans = _spans(t, d["state"])
    seen = sorted({s for _, _, s in spans if s in PHASES})
    written = []

    def fig3(name: str, title: str, series: Any, ylabel: str) -> None:
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for j in range(3):
            for a, b, s in spans:
                if s in PHASES:
                    axes[j].axvspan(a, b, color=PHASES[s][1], lw=0)
            for label, y, style in series(j):
                axes[j].plot(t, y, style, lw=0.8, label=label)
            axes[j].set_ylabel(f"{joint_names[j]} {ylabel}")
        handles, _ = axes[0].get_legend_handles_labels()
        handles += [Patch(color=PHASES[s][1], label=PHASES[s][0]) for s in seen]
        axes[0].legend(handles=handles, loc="upper right", fontsize=7, ncol=2)
        axes[0].set_title(title)
        axes[-1].set_xlabel("t (s)")
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=100)
        plt.close(fig)
        written.append(p)

    fig3(
        "tracking.png",
        "position tracking",
        lambda j: [("q_ref", d[f"q_ref{j + 1}"], "k:"), ("q", d[f"q{j + 1}"], "-")],
        "(rad)",
    )

    def errors(j: int) -> list[tuple[str, Any, str]]:
        e = [("reply: q - q_ref_meas", d[f"q{j + 1}"] - d[f"q_ref_meas{j + 1}"], "-")]
        if q_true is not None:
            e.append(("true: q_true - q_ref", q_true[:, j] - d[f"q_ref{j + 1}"], "-"))
        return e

    fig3(
        "error.png",
        "tracking error at each reply's instant"
        + (", and the arm's true error" if q_true is not None else ""),
        errors,
        "e (rad)",
    )
    fig3("torque.png", "commanded torque", lambda j: [("tau", d[f"tau{j + 1}"], "-")], "(N m)")
    fig3(
        "disturbance.png",
        "disturbance estimate D_hat",
        lambda j: [("D_hat", d[f"dhat{j + 1}"], "-")],
        "(N m)",
    )
    written.append(_timing(plt, d, out))
    return written


def _timing(plt: Any, d: dict[str, np.ndarray], out: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    late = d["lateness_us"][np.isfinite(d["lateness_us"])]
    ax = axes[0]
    if late.size and np.any(late != 0.0):
        ax.hist(late, bins=100, log=True)
        p99 = float(np.percentile(late, 99))
        ax.axvline(p99, color="C1", ls="--", label=f"p99 {p99:.0f} us")
        ax.legend(fontsize=8)
        ax.set_title(f"wake-up lateness: median {np.median(late):.1f} us")
    else:
        ax.text(0.5, 0.5, "no lateness recorded:\nreplies pacing (each cycle waits for\nthe motors' replies; "
                "no deadlines)", ha="center", va="center", transform=ax.transAxes)  # fmt: skip
        ax.set_title("wake-up lateness")
    ax.set_xlabel("lateness (us)")
    co = d["compute_us"][np.isfinite(d["compute_us"])]
    ax = axes[1]
    if co.size:
        ax.hist(co, bins=100, log=True)
        p99 = float(np.percentile(co, 99))
        ax.axvline(p99, color="C1", ls="--", label=f"p99 {p99:.0f} us")
        ax.axvline(BUDGET_US, color="C3", lw=1.5, label="1 ms budget")
        ax.legend(fontsize=8)
        ax.set_title(f"compute per cycle: median {np.median(co):.1f} us")
    ax.set_xlabel("compute (us)")
    fig.tight_layout()
    p = out / "timing.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p
