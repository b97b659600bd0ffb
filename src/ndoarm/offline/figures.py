"""Figures of the offline comparison, laid out like the paper's Figs. 3-8 (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ndoarm.offline.metrics import nan_as_inf

if TYPE_CHECKING:
    from ndoarm.offline.trace import Trace

JOINTS = ("joint 1", "joint 2", "joint 3")


def _save(fig: plt.Figure, path: Path) -> None:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def comparison_figures(traces: dict[str, Trace], out: Path) -> list[Path]:
    written: list[Path] = []
    main = traces.get("ndo-bgftsmc") or next(iter(traces.values()))
    mode = main.mode

    # Fig. 3: total disturbance and its estimate, with a zoom on the step near 1.57 s
    if main.has_observer:
        fig, axes = plt.subplots(3, 2, figsize=(11, 8), gridspec_kw={"width_ratios": [3, 1]})
        for j in range(3):
            ax, az = axes[j]
            ax.plot(main.t, main.D[:, j], label="D (true)", lw=1.0)
            ax.plot(main.t, main.dhat[:, j], "--", label="D_hat (NDO)", lw=1.0)
            ax.set_ylabel(f"{JOINTS[j]} (N m)")
            sel = (main.t > 1.5) & (main.t < 1.7)
            az.plot(main.t[sel], main.D[sel, j], lw=1.0)
            az.plot(main.t[sel], main.dhat[sel, j], "--", lw=1.0)
            az.set_title("zoom 1.5-1.7 s", fontsize=8)
        axes[0, 0].legend(loc="upper right")
        axes[0, 0].set_title(f"{main.controller}: total disturbance and estimate ({mode})")
        axes[-1, 0].set_xlabel("t (s)")
        _save(fig, p := out / "fig3_disturbance.png")
        written.append(p)

        # Fig. 4: the compensated torque of the proposed controller and its NDO part
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for j in range(3):
            axes[j].plot(main.t, main.tau[:, j], label="tau (total)", lw=0.8)
            axes[j].plot(main.t, -main.dhat[:, j], label="-D_hat (compensation)", lw=0.8)
            axes[j].set_ylabel(f"{JOINTS[j]} (N m)")
        axes[0].legend(loc="upper right")
        axes[0].set_title(f"{main.controller}: torque and disturbance compensation ({mode})")
        axes[-1].set_xlabel("t (s)")
        _save(fig, p := out / "fig4_compensated_torque.png")
        written.append(p)

    # Fig. 5: the controllers' torques (clipped at 0.245 s to leave out the start-up spike)
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for name, tr in traces.items():
        sel = tr.t >= 0.245
        for j in range(3):
            axes[j].plot(tr.t[sel], tr.tau[sel, j], lw=0.7, label=name)
    for j in range(3):
        axes[j].set_ylabel(f"{JOINTS[j]} (N m)")
    axes[0].legend(loc="upper right", fontsize=7)
    axes[0].set_title(f"control torques after 0.245 s ({mode})")
    axes[-1].set_xlabel("t (s)")
    _save(fig, p := out / "fig5_torques.png")
    written.append(p)

    # Figs. 6-8: position tracking, velocity tracking, errors
    for fname, title, key, ref in (
        ("fig6_position.png", "position tracking (rad)", "q", "q_ref"),
        ("fig7_velocity.png", "velocity tracking (rad/s)", "qd", "qd_ref"),
    ):
        fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
        for j in range(3):
            axes[j].plot(main.t, getattr(main, ref)[:, j], "k:", lw=1.2, label="reference")
            for name, tr in traces.items():
                axes[j].plot(tr.t, getattr(tr, key)[:, j], lw=0.8, label=name)
            axes[j].set_ylabel(JOINTS[j])
        axes[0].legend(loc="upper right", fontsize=7)
        axes[0].set_title(f"{title} ({mode})")
        axes[-1].set_xlabel("t (s)")
        _save(fig, p := out / fname)
        written.append(p)

    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    for name, tr in traces.items():
        e = tr.q - tr.q_ref
        for j in range(3):
            axes[j].plot(tr.t, np.abs(e[:, j]) + 1e-12, lw=0.7, label=name)
    for j in range(3):
        axes[j].set_yscale("log")
        axes[j].set_ylabel(f"|e| {JOINTS[j]} (rad)")
    axes[0].legend(loc="upper right", fontsize=7)
    axes[0].set_title(f"tracking errors ({mode})")
    axes[-1].set_xlabel("t (s)")
    _save(fig, p := out / "fig8_errors.png")
    written.append(p)
    return written


SWEEP_PLOTS = (("mse_after_1s", "MSE after 1 s (rad²)"), ("torque_tv", "torque TV (N m/s)"))
SWEEP_FACTORS = (("hbar", "hbar"), ("payload_kg", "payload (kg)"), ("friction", "plant friction ×"))


def sweep_figure(rows: list[dict], path: Path) -> Path:
    """Each metric's worst case per controller against each factor (worst over the other factors and
    over quantization on / off), one line per scenario / controller, log scale."""
    keys = sorted({f"{r['scenario']}/{r['controller']}" for r in rows})
    fig, axes = plt.subplots(len(SWEEP_PLOTS), len(SWEEP_FACTORS), figsize=(13, 7), squeeze=False)
    for i, (m, label) in enumerate(SWEEP_PLOTS):
        for j, (f, flabel) in enumerate(SWEEP_FACTORS):
            ax = axes[i][j]
            for n, key in enumerate(keys):
                mine = [r for r in rows if f"{r['scenario']}/{r['controller']}" == key]
                xs = sorted({r[f] for r in mine})
                if len(xs) < 2:
                    continue
                # a diverged run's NaN counts as the worst (max() would keep or drop it by order)
                ys = [max(nan_as_inf(r[m]) for r in mine if r[f] == x) for x in xs]
                ax.plot(xs, ys, marker="o", label=key, color=f"C{n % 10}")
            ax.set_yscale("log")
            ax.set_xlabel(flabel)
            ax.set_ylabel(f"worst {label}")
            ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Robustness sweep (sampled, 1 kHz): worst case per controller")
    _save(fig, path)
    return path
