"""The results people read, rendered from report.json: the README's results section and
docs/results.md (with claims.md's tables), so that no number in them is typed by hand."""

from __future__ import annotations

import numpy as np

from bpm_control.campaign.claims import auc, claims_table, has_solver_errors

README_START = "<!-- results: rendered from docs/campaign/report.json by scripts/render_results.py -->"
README_END = "<!-- end of results -->"


def command(report: dict) -> str:
    """The `evaluate` command that makes a report with these settings."""
    c = report["config"]
    parts = ["bpm-control evaluate"]
    if "split" in c:
        parts.append(f"--split {c['split']}")
    parts += [
        f"--seeds {c['seeds']}",
        f"--modes {','.join(c['modes'])}",
        f"--degrees {','.join(str(d) for d in c['degrees'])}",
        f"--methods {','.join(c['methods'])}",
        f"--episodes {c['episodes']}",
        f"--eval-episodes {c['eval_episodes']}",
        "--out docs/campaign",
    ]
    return " ".join(parts)


def source(report: dict) -> str:
    """Where the report came from, in one or two sentences."""
    p = report.get("provenance") or {}
    commits = sorted({str(r.get("commit")) for r in report["runs"]})
    names = ""
    methods = report["config"].get("methods", [])
    if (report["config"].get("bpm_config") or {}).get("model_proposes") and "bpm-model" not in methods:
        bpms = " and ".join(f"`{m}`" for m in methods if m.startswith("bpm"))
        names = f" Its {bpms} runs had the model candidate on (what `bpm-model` names now)."
    if not p.get("commit") or commits == ["None"]:
        return (
            "The report records no commit or machine (it predates provenance): rerun the command "
            "to make one that does." + names
        )
    mixed = (
        f" Its runs come from {len(commits)} commits (resumed with --allow-mixed)."
        if len(commits) > 1
        else ""
    )
    return (
        f"Made at commit `{p['commit'][:10]}`{' (uncommitted changes)' if p.get('dirty') else ''}, "
        f"{p.get('started_utc')} to {p.get('ended_utc')}, on {p.get('cpu_cores')} cores "
        f"({p.get('cpu_model')}), Python {p.get('python')}, torch {p.get('packages', {}).get('torch')}."
        + mixed
        + names
    )


def success_table(report: dict) -> str:
    """Mean final success and mean AUC over the cells, per method and mode."""
    runs = [r for r in report["runs"] if not has_solver_errors(r)]
    modes = sorted({r["mode"] for r in runs})
    methods = [m for m in report["config"].get("methods", []) if any(r["method"] == m for r in runs)]
    lines = [
        "| method | " + " | ".join(f"{m}: final / AUC" for m in modes) + " |",
        "|---|" + "---|" * len(modes),
    ]
    for method in methods:
        cells = []
        for mode in modes:
            chosen = [r for r in runs if r["method"] == method and r["mode"] == mode]
            finals = [r["eval_success_rate"] for r in chosen]
            aucs = [a for a in (auc(r) for r in chosen) if np.isfinite(a)]
            cells.append(
                f"{np.mean(finals):.2f} / {np.mean(aucs):.2f}"
                if finals and aucs
                else f"{np.mean(finals):.2f} / –"
                if finals
                else "–"
            )
        lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _scope(report: dict) -> str:
    c = report["config"]
    seeds = (
        f"{c['seeds']} seeds of the {c['split']} split"
        if "split" in c
        else f"{c['seeds']} seeds (before the split)"
    )
    return (
        f"{len(report['runs'])} adaptation runs: {', '.join(c['modes'])} × degrees "
        f"{', '.join(str(d) for d in c['degrees'])} × {seeds} × {len(c['methods'])} methods, "
        f"{c['episodes']} episodes each, {c['eval_episodes']} evaluation targets per checkpoint"
    )


def readme_section(report: dict) -> str:
    """The README's results section (between README_START and README_END)."""
    return "\n".join(
        [
            README_START,
            f"The fault campaign ({_scope(report)}), from `{command(report)}`. {source(report)}",
            "",
            "Mean over the cells of the evaluation success after the last episode (final) and of the",
            "success over the adaptation episodes (AUC):",
            "",
            success_table(report),
            "",
            "The paper's claims, judged by one rule, with the cells used and those left out: "
            "[docs/campaign/claims.md](docs/campaign/claims.md); everything in one page: "
            "[docs/results.md](docs/results.md).",
            README_END,
        ]
    )


def results_page(report: dict) -> str:
    """docs/results.md: the scope, the source, the success table, claims.md's tables, the figures."""
    return "\n".join(
        [
            "# Results",
            "",
            "Rendered from docs/campaign/report.json by scripts/render_results.py; edit neither by hand.",
            "",
            f"The fault campaign: {_scope(report)}.",
            "",
            f"    {command(report)}",
            "",
            source(report),
            "",
            "## Success per method and mode",
            "",
            success_table(report),
            "",
            "## The paper's claims, the targets, the comparisons",
            "",
            claims_table(report).rstrip("\n"),
            "",
            "## Figures",
            "",
            "![learning curves](campaign/learning_curves.png)",
            "",
            "![success per degree](campaign/success_boxes.png)",
            "",
        ]
    )


def replace_section(text: str, section: str) -> str:
    """`text` with its README_START … README_END block replaced by `section` (one error if absent)."""
    start, end = text.find(README_START), text.find(README_END)
    if start < 0 or end < start:
        raise ValueError("the README has no results block (README_START … README_END) to replace")
    return text[:start] + section + text[end + len(README_END) :]
