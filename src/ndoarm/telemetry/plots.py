"""The plots of a recording (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ndoarm.telemetry.files import load_recording


def plot_recording(path: str | Path, out_dir: str | Path) -> list[Path]:
    """PNGs of a recording: tracking, error, torque, disturbance estimate, timing histogram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = load_recording(path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = d["t"]
    written = []

    def fig3(name: str, title: str, series: Any, ylabel: str) -> None:
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for j in range(3):
            for label, y, style in series(j):
                axes[j].plot(t, y, style, lw=0.8, label=label)
            axes[j].set_ylabel(f"joint {j + 1} {ylabel}")
        axes[0].legend(loc="upper right", fontsize=7)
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
    fig3(
        "error.png",
        "tracking error q - q_ref",
        lambda j: [("e", d[f"q{j + 1}"] - d[f"q_ref{j + 1}"], "-")],
        "(rad)",
    )
    fig3("torque.png", "commanded torque", lambda j: [("tau", d[f"tau{j + 1}"], "-")], "(N m)")
    fig3(
        "disturbance.png",
        "disturbance estimate D_hat",
        lambda j: [("D_hat", d[f"dhat{j + 1}"], "-")],
        "(N m)",
    )
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, key in zip(axes, ("lateness_us", "compute_us"), strict=True):
        x = d[key][np.isfinite(d[key])]
        ax.hist(x, bins=100, log=True)
        ax.set_xlabel(key.replace("_us", " (us)"))
        ax.set_title(f"{key}: median {np.median(x) if x.size else float('nan'):.1f} us")
    fig.tight_layout()
    p = out / "timing.png"
    fig.savefig(p, dpi=100)
    plt.close(fig)
    written.append(p)
    return written
