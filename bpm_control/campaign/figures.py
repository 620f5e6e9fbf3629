"""The paper's figures from a report: success learning curves (Fig. 3) and success box plots by
degree (Fig. 4), each as PNG (150 dpi) and SVG, with the plotted numbers in figures.json.

Each in two sizes with 8-pt text, so they read printed as they are: a page (7 in wide, the modes
side by side) and a paper column (3.5 in, `_column`, the modes one above the other). The learning curves
show at most `CURVES_PER_PANEL` methods in a panel (the learners against the references in
`learning_curves`, the other methods in `learning_curves_more`), each its median over runs with
the interquartile band: seven overlapping bands read as none."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from bpm_control.campaign.claims import bootstrap_ci
from bpm_control.learning.common.files import atomic_write

DPI = 150
STYLE = {  # one colour per method of campaign/methods.py
    "bpm": "C0",
    "bpm-model": "C6",
    "bpm-nofilter": "C1",
    "ddpg-finetune": "C2",
    "ddpg-finetune-library": "C3",
    "ddpg-scratch": "C4",
    "itae": "C5",
    "model": "C8",
    "oracle": "black",
    "pi0": "C7",
}
DASHES = {"oracle": "--", "pi0": ":"}  # the references, not learners
WINDOW = 3  # episodes in each run's running mean before the curves are averaged
PAGE_WIDTH_IN = 7.0
COLUMN_WIDTH_IN = 3.5
PANEL_HEIGHT_IN = 2.4  # a page figure's row of panels
COLUMN_PANEL_HEIGHT_IN = 1.7  # each of a column figure's stacked panels
SIZES = ("page", "column")  # every figure in both; the column one's file name ends in _column
FONT_PT = 8
CURVES_PER_PANEL = 4
MAIN_CURVES = ("bpm", "bpm-nofilter", "ddpg-finetune", "oracle")  # the first figure's methods


def _pyplot():
    """pyplot on the file-only Agg backend, chosen here rather than at import (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    matplotlib.rcParams["svg.hashsalt"] = "bpm_control"  # the same report gives the same SVG
    matplotlib.rcParams["font.size"] = FONT_PT
    import matplotlib.pyplot as plt

    return plt


def _methods(report: dict) -> list[str]:
    present = {r["method"] for r in report["runs"]}
    return [m for m in STYLE if m in present] + sorted(present - set(STYLE))


def _panels(plt, n: int, size: str):
    """A figure with `n` panels sharing the success axis: side by side on a page, stacked in a column."""
    if size == "page":
        fig, axes = plt.subplots(1, n, figsize=(PAGE_WIDTH_IN, PANEL_HEIGHT_IN), squeeze=False, sharey=True)
    else:
        fig, axes = plt.subplots(
            n, 1, figsize=(COLUMN_WIDTH_IN, COLUMN_PANEL_HEIGHT_IN * n + 0.6), squeeze=False, sharex=True
        )
    return fig, list(axes.flat)


def _sized(path: Path, size: str) -> Path:
    return path if size == "page" else path.with_name(path.name + "_column")


LINE_BREAK = {"page": " ", "column": "\n"}  # a legend title on one line, or on two in a column


def _legend_columns(n: int, size: str) -> int:
    return n if size == "page" else min(n, 2)


def _save(fig, path: Path) -> list[Path]:
    """PNG and SVG, each written atomically (a failed write leaves the previous figure intact)."""
    png, svg = path.with_suffix(".png"), path.with_suffix(".svg")
    atomic_write(
        png, lambda f: fig.savefig(f, format="png", dpi=DPI, bbox_inches="tight", metadata={"Software": None})
    )
    atomic_write(svg, lambda f: fig.savefig(f, format="svg", bbox_inches="tight", metadata={"Date": None}))
    return [png, svg]


def curve_data(report: dict, window: int = WINDOW) -> dict:
    """Per mode and method: each run's success as a running mean over `window` episodes (ending at
    the episode plotted); over runs its median and quartiles (what the figure draws), its mean with
    a 95 % bootstrap band, n runs."""
    out: dict = {}
    for mode in sorted({r["mode"] for r in report["runs"]}):
        for method in _methods(report):
            curves = [
                [float(e["success"]) for e in r["episodes"]]
                for r in report["runs"]
                if r["mode"] == mode and r["method"] == method and r["episodes"]
            ]
            if not curves:
                continue
            n = min(len(c) for c in curves)
            w = min(window, n)  # short runs (a smoke campaign): a shorter window
            kernel = np.ones(w) / w
            data = np.array([np.convolve(c[:n], kernel, mode="valid") for c in curves])
            n = data.shape[1]
            band = np.array([bootstrap_ci(data[:, t]) for t in range(n)])
            out.setdefault(mode, {})[method] = {
                "n": len(curves),
                "first_episode": w,
                "median": np.median(data, axis=0).tolist(),
                "q25": np.quantile(data, 0.25, axis=0).tolist(),
                "q75": np.quantile(data, 0.75, axis=0).tolist(),
                "mean": data.mean(axis=0).tolist(),
                "ci_low": band[:, 0].tolist(),
                "ci_high": band[:, 1].tolist(),
            }
    return out


def curve_groups(methods: list[str]) -> list[list[str]]:
    """The methods of each learning-curve figure, at most `CURVES_PER_PANEL` in one: the main
    learners and the oracle first, then the others."""
    main = [m for m in MAIN_CURVES if m in methods]
    rest = [m for m in methods if m not in main]
    groups = [main] if main else []
    groups += [rest[i : i + CURVES_PER_PANEL] for i in range(0, len(rest), CURVES_PER_PANEL)]
    return groups


def learning_curves(report: dict, path: Path) -> list[Path]:
    """Success per adaptation episode, median over runs with the interquartile band, one panel per
    mode; one figure per group of methods (`curve_groups`): `path`, then `path`_more, ..."""
    plt = _pyplot()
    data = curve_data(report)
    modes = sorted(data)
    if not modes:  # no adaptation episodes in the report: say so rather than draw nothing
        fig, ax = plt.subplots(figsize=(PAGE_WIDTH_IN / 2, PANEL_HEIGHT_IN))
        ax.text(0.5, 0.5, "no adaptation episodes in this report", ha="center", va="center")
        ax.set_axis_off()
        paths = _save(fig, path)
        plt.close(fig)
        return paths
    present = [m for m in _methods(report) if any(m in data[mode] for mode in modes)]
    paths: list[Path] = []
    for size in SIZES:
        for k, group in enumerate(curve_groups(present)):
            target = path if k == 0 else path.with_name(path.name + ("_more" if k == 1 else f"_more{k}"))
            paths += _curve_figure(plt, data, modes, group, _sized(target, size), size)
    return paths


def _curve_figure(plt, data: dict, modes: list[str], methods: list[str], path: Path, size: str) -> list[Path]:
    from matplotlib.ticker import MaxNLocator

    fig, axes = _panels(plt, len(modes), size)
    for ax, mode in zip(axes, modes):
        for method in methods:
            d = data[mode].get(method)
            if d is None:
                continue
            x = np.arange(d["first_episode"], d["first_episode"] + len(d["median"]))
            color = STYLE.get(method, "k")
            ax.plot(
                x, d["median"], color=color, linestyle=DASHES.get(method, "-"), label=method, linewidth=1.4
            )
            if method not in DASHES:
                ax.fill_between(x, d["q25"], d["q75"], color=color, alpha=0.15, linewidth=0)
        ax.set_title(mode)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    for ax in axes if size == "page" else axes[-1:]:  # a column's panels share the bottom one's
        ax.set_xlabel("adaptation episode")
    for ax in axes[:1] if size == "page" else axes:
        ax.set_ylabel(f"success ({WINDOW}-ep. mean)")
    handles, labels = [], []
    for ax in axes:  # every method drawn in some panel, once
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    shown = {mode: data[mode] for mode in modes}
    fig.legend(
        handles,
        labels,
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=_legend_columns(len(labels), size),
        frameon=False,
        title=f"median over {_n_text(shown)} runs per curve,{LINE_BREAK[size]}band: interquartile range",
    )
    fig.tight_layout()
    paths = _save(fig, path)
    plt.close(fig)
    return paths


def _n_text(data: dict) -> str:
    ns = sorted({d["n"] for per_mode in data.values() for d in per_mode.values()})
    return str(ns[0]) if len(ns) == 1 else f"{ns[0]}–{ns[-1]}"


def box_data(report: dict) -> dict:
    """Per mode, degree and method: the final evaluation success of every run."""
    out: dict = {}
    for r in report["runs"]:
        out.setdefault(r["mode"], {}).setdefault(str(r["degree"]), {}).setdefault(r["method"], []).append(
            r["eval_success_rate"]
        )
    return out


def _box_with_points(ax, values: list[float], x: float, width: float, color: str, rng) -> None:
    """One box at x (median line, no fliers) with every run as a jittered point."""
    box = ax.boxplot(
        [values],
        positions=[x],
        widths=width * 0.85,
        patch_artist=True,
        manage_ticks=False,
        showfliers=False,
        medianprops={"color": "black", "linewidth": 1.8},
    )
    box["boxes"][0].set(facecolor=color, alpha=0.35, edgecolor=color)
    ax.scatter(
        x + rng.uniform(-0.25, 0.25, len(values)) * width,
        values,
        s=9,
        color=color,
        edgecolor="black",
        linewidth=0.3,
        zorder=3,
    )


def success_boxes(report: dict, path: Path) -> list[Path]:
    """Fig. 4 style: final success per degree, one box per method (median line, every run as a
    point); a page figure and a column one."""
    return [p for size in SIZES for p in _box_figure(report, _sized(path, size), size)]


def _box_figure(report: dict, path: Path, size: str) -> list[Path]:
    plt = _pyplot()
    data = box_data(report)
    modes, methods = sorted(data), _methods(report)
    degrees = sorted({r["degree"] for r in report["runs"]})
    width = 0.8 / max(1, len(methods))
    rng = np.random.default_rng(0)  # point jitter only
    fig, axes = _panels(plt, len(modes), size)
    for ax, mode in zip(axes, modes):
        for i, method in enumerate(methods):
            color = STYLE.get(method, "k")
            for d in degrees:
                values = data[mode].get(str(d), {}).get(method)
                if not values:
                    continue
                x = d + (i - (len(methods) - 1) / 2) * width
                _box_with_points(ax, values, x, width, color, rng)
        ax.set_xticks(degrees)
        ax.set_title(mode)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(axis="y", alpha=0.3)
    for ax in axes if size == "page" else axes[-1:]:
        ax.set_xlabel("faulty joints")
    for ax in axes[:1] if size == "page" else axes:
        ax.set_ylabel("final success" if size == "column" else "final evaluation success")
    for method in methods:
        axes[-1].plot([], [], color=STYLE.get(method, "k"), linewidth=6, alpha=0.5, label=method)
    n = sorted(
        {
            len(v)
            for per_mode in data.values()
            for per_degree in per_mode.values()
            for v in per_degree.values()
        }
    )
    fig.legend(
        loc="upper center",
        bbox_to_anchor=(0.5, 0.0),
        ncol=4 if size == "page" else 2,
        frameon=False,
        title=f"n = {n[0] if len(n) == 1 else f'{n[0]}–{n[-1]}'} seeds per box",
    )
    fig.tight_layout()
    paths = _save(fig, path)
    plt.close(fig)
    return paths


def write_figures(report: dict, out: Path) -> list[Path]:
    """Both figures in both sizes (PNG + SVG) and figures.json with the numbers they show."""
    out.mkdir(parents=True, exist_ok=True)
    paths = learning_curves(report, out / "learning_curves") + success_boxes(report, out / "success_boxes")
    numbers = out / "figures.json"
    text = json.dumps({"learning_curves": curve_data(report), "success_boxes": box_data(report)}, indent=1)
    atomic_write(numbers, lambda f: f.write(text.encode()))
    return paths + [numbers]
