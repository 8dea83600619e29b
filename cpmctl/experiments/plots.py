"""PNG figures like the paper's Figs. 3-6 (matplotlib, imported lazily: it is the [plot] extra)."""

from __future__ import annotations

import os

import numpy as np

from cpmctl.errors import CpmError
from cpmctl.experiments.trace import RunTrace

XI_LABELS = ("cylinder $\\xi_1^1$ [mm]", "plane $\\xi_2^1$ [mm]", "pitch $\\xi_3^1$ [deg]")


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise CpmError("--plot needs matplotlib: pip install 'cpmctl[plot]'") from None
    return plt


def plot_runs(name: str, path, runs: dict[str, RunTrace], out_dir: str) -> list[str]:
    """Write <out_dir>/<name>-{path,xi,voltage}.png; returns the file paths."""
    plt = _pyplot()
    os.makedirs(out_dir, exist_ok=True)
    files = []
    ref = np.vstack([path.outline(400), path.outline(400)[:1]])  # closed

    # Output space: 3D view and the view in the path's own plane (y_c1, y_c2).
    fig = plt.figure(figsize=(11, 5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    ax3.plot(*(1e3 * ref.T), "k--", lw=1, label="desired path")
    ref_c = path.to_frame(ref)
    ax2.plot(1e3 * ref_c[:, 0], 1e3 * ref_c[:, 1], "k--", lw=1, label="desired path")
    for label, tr in runs.items():
        ax3.plot(*(1e3 * tr.y.T), lw=1.2, label=label)
        yc = path.to_frame(tr.y)
        ax2.plot(1e3 * yc[:, 0], 1e3 * yc[:, 1], lw=1.2, label=label)
        ax2.plot(1e3 * yc[0, 0], 1e3 * yc[0, 1], "o", ms=4, color=ax2.lines[-1].get_color())
    ax3.set_xlabel("$y_1$ [mm]")
    ax3.set_ylabel("$y_2$ [mm]")
    ax3.set_zlabel("$y_3$ [mm]")
    ax3.legend(fontsize=8)
    ax2.set_aspect("equal")
    ax2.set_xlabel("$y_{c1}$ [mm]")
    ax2.set_ylabel("$y_{c2}$ [mm]")
    ax2.set_title("in the path's plane (start: dot)")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(f"{name}: wrist path in the output space")
    files.append(_save(fig, out_dir, f"{name}-path.png"))

    # Transversal states vs time (Figs. 3 and 5).
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for label, tr in runs.items():
        axes[0].plot(tr.t, 1e3 * tr.xi[:, 0], lw=1, label=label)
        axes[1].plot(tr.t, 1e3 * tr.xi[:, 2], lw=1, label=label)
        axes[2].plot(tr.t, np.degrees(tr.xi[:, 4]), lw=1, label=label)
    for ax, lab in zip(axes, XI_LABELS, strict=True):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{name}: transformed states $\\xi$ (20)")
    files.append(_save(fig, out_dir, f"{name}-xi.png"))

    # Voltages vs time (Fig. 6).
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for label, tr in runs.items():
        for i, ax in enumerate(axes):
            ax.plot(tr.t, tr.u[:, i], lw=0.8, label=label)
    for i, (ax, joint) in enumerate(zip(axes, ("waist", "shoulder", "elbow", "wrist"), strict=True)):
        ax.set_ylabel(f"$u_{i + 1}$ {joint} [V]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"{name}: motor voltages")
    files.append(_save(fig, out_dir, f"{name}-voltage.png"))
    return files


def plot_sweep(name: str, errors: dict[str, list[float]], out_dir: str) -> list[str]:
    """Histogram of the per-sample transversal max error for each controller."""
    plt = _pyplot()
    os.makedirs(out_dir, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    finite = [v for vals in errors.values() for v in vals if np.isfinite(v)]
    top = max(finite) if finite else 1.0
    bins = np.linspace(0, max(top, 3.0) * 1.05, 30)
    for label, vals in errors.items():
        ax.hist([v for v in vals if np.isfinite(v)], bins=bins, alpha=0.6, label=label)
    ax.axvline(3.0, color="k", ls="--", lw=1, label="3 mm")
    ax.set_xlabel("transversal max error after settling [mm]")
    ax.set_ylabel("samples")
    ax.legend()
    ax.set_title(f"{name}: random true plants")
    return [_save(fig, out_dir, f"{name}-hist.png")]


def _save(fig, out_dir: str, fname: str) -> str:
    path = os.path.join(out_dir, fname)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
