"""The paper's figures from a report: learning curves (Fig. 3) and success box plots (Fig. 4)."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    """pyplot on the file-only Agg backend, chosen here rather than at import (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def learning_curves(report: dict, path: Path, window: int = 3) -> None:
    """Per mode: success over adaptation episodes for each method (running mean over `window`
    episodes; mean over runs with the interquartile range shaded)."""
    plt = _pyplot()
    modes = sorted({r["mode"] for r in report["runs"]})
    methods = sorted({r["method"] for r in report["runs"]})
    fig, axes = plt.subplots(1, len(modes), figsize=(5 * len(modes), 3.6), squeeze=False)
    kernel = np.ones(window) / window
    for ax, mode in zip(axes[0], modes):
        for i, method in enumerate(methods):
            curves = [[float(e["success"]) for e in r["episodes"]] for r in report["runs"]
                      if r["mode"] == mode and r["method"] == method and len(r["episodes"]) >= window]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            data = np.array([np.convolve(c[:n], kernel, mode="valid") for c in curves])
            q1, q3 = np.percentile(data, [25, 75], axis=0)
            mean = data.mean(axis=0)
            x = np.arange(window, n + 1)
            ax.plot(x, mean, color=f"C{i}", label=method)
            ax.fill_between(x, q1, q3, color=f"C{i}", alpha=0.15)
        ax.set_title(f"{mode}")
        ax.set_xlabel("adaptation episode")
        ax.set_ylabel(f"success (mean of runs, {window}-episode window; IQR)")
        ax.set_ylim(-0.05, 1.05)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def success_boxes(report: dict, path: Path) -> None:
    """Per mode: evaluation success per degree, one box per method."""
    plt = _pyplot()
    modes = sorted({r["mode"] for r in report["runs"]})
    methods = sorted({r["method"] for r in report["runs"]})
    degrees = sorted({r["degree"] for r in report["runs"]})
    fig, axes = plt.subplots(1, len(modes), figsize=(5 * len(modes), 3.6), squeeze=False)
    width = 0.8 / max(1, len(methods))
    for ax, mode in zip(axes[0], modes):
        for i, method in enumerate(methods):
            data = [[r["eval_success_rate"] for r in report["runs"]
                     if r["mode"] == mode and r["method"] == method and r["degree"] == d] or [np.nan] for d in degrees]
            positions = [d + (i - (len(methods) - 1) / 2) * width for d in degrees]
            box = ax.boxplot(data, positions=positions, widths=width * 0.9, patch_artist=True, manage_ticks=False)
            for patch in box["boxes"]:
                patch.set_facecolor(f"C{i}")
            ax.plot([], [], color=f"C{i}", label=method, linewidth=6)
        ax.set_xticks(degrees)
        ax.set_title(mode)
        ax.set_xlabel("faulty joints")
        ax.set_ylabel("evaluation success rate")
        ax.set_ylim(-0.05, 1.05)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_figures(report: dict, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "learning_curves.png", out / "success_boxes.png"]
    learning_curves(report, paths[0])
    success_boxes(report, paths[1])
    return paths
