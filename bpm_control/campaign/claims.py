"""The paper's claims and the must-reach targets (TARGETS, data), checked against a report
(DIR/claims.md): paired statistics per (mode, degree, seed) — the same joints for every method — with
bootstrap CIs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BASELINE = "ddpg-finetune"
NO_DATA = "no data"
BOOTSTRAP_DRAWS = 2_000
BOOTSTRAP_SEED = 0


def has_solver_errors(run: dict) -> bool:
    """A run in which the QP backend raised: its numbers measure a broken solver, not the method."""
    return run.get("controller", {}).get("solver_errors", 0) > 0


def _runs(report: dict, **match) -> list[dict]:
    """The runs matching `match`, runs with solver errors left out (claims_table lists them)."""
    return [
        r for r in report["runs"] if all(r[k] == v for k, v in match.items()) and not has_solver_errors(r)
    ]


def solver_error_line(report: dict) -> str:
    marked = [r for r in report["runs"] if has_solver_errors(r)]
    if not marked:
        return ""
    names = ", ".join(
        f"{r['method']} {r['mode']} d{r['degree']} s{r['seed']} ({r['controller']['solver_errors']} of "
        f"{r['controller']['steps']})"
        for r in marked
    )
    return f"\n\nLeft out of every number above, for QP solver errors: {names}."


def auc(run: dict) -> float:
    """Area under the learning curve: the mean success over the adaptation episodes."""
    return float(np.mean([e["success"] for e in run["episodes"]])) if run["episodes"] else float("nan")


def to_success(run: dict, budget: int) -> int:
    """Episodes to the first success, a run that never succeeded counting budget + 1."""
    return run["episodes_to_success"] or budget + 1


def after(run: dict, episodes: int) -> float:
    """Evaluation success after `episodes` episodes (the final one when that checkpoint is absent)."""
    return float(run.get("eval_after", {}).get(str(episodes), run["eval_success_rate"]))


METRICS = {
    "final": lambda r, budget: r["eval_success_rate"],
    "auc": lambda r, budget: auc(r),
    "after5": lambda r, budget: after(r, 5),
    "after10": lambda r, budget: after(r, 10),
    "to_success": lambda r, budget: float(to_success(r, budget)),
}


def bootstrap_ci(values: np.ndarray, statistic=np.mean, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of `statistic` (seeded: the same report gives the same table)."""
    values = np.asarray(values, float)
    if len(values) == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    draws = statistic(values[rng.integers(0, len(values), (BOOTSTRAP_DRAWS, len(values)))], axis=1)
    lo, hi = np.percentile(draws, [100 * (1 - level) / 2, 100 * (1 + level) / 2])
    return float(lo), float(hi)


def paired(report: dict, a: str, b: str, metric: str, **match) -> dict:
    """Per cell (mode, degree, seed) that both methods ran: a's and b's metric and their difference."""
    budget = int(report["config"].get("episodes", 20))
    cells: dict[tuple, dict] = {}
    for r in _runs(report, **match):
        if r["method"] in (a, b):
            cells.setdefault((r["mode"], r["degree"], r["seed"]), {})[r["method"]] = METRICS[metric](
                r, budget
            )
    pairs = [(c[a], c[b]) for c in cells.values() if a in c and b in c]
    if not pairs:
        return {"n": 0}
    va, vb = np.array(pairs).T
    diff = va - vb
    sign = -1 if metric == "to_success" else 1  # fewer episodes to success is better
    return {
        "n": len(pairs),
        "a_median": float(np.median(va)),
        "b_median": float(np.median(vb)),
        "a_mean": float(va.mean()),
        "b_mean": float(vb.mean()),
        "diff_mean": float(diff.mean()),
        "diff_ci": bootstrap_ci(diff),
        "wins": int((sign * diff > 0).sum()),
        "ties": int((diff == 0).sum()),
        "losses": int((sign * diff < 0).sum()),
    }


def _fmt_pair(p: dict, a: str, b: str) -> str:
    if not p["n"]:
        return NO_DATA
    lo, hi = p["diff_ci"]
    return (
        f"{a} {p['a_mean']:.2f} vs {b} {p['b_mean']:.2f} "
        f"(mean; medians {p['a_median']:.2f} / {p['b_median']:.2f}), "
        f"diff {p['diff_mean']:+.2f} [95% CI {lo:+.2f}, {hi:+.2f}], "
        f"W/T/L {p['wins']}/{p['ties']}/{p['losses']}, n={p['n']}"
    )


def clearly_above(p: dict) -> bool:
    """a above b: the paired difference's 95% bootstrap interval lies above zero (a mean a hair above
    zero with an interval across it is a tie, not a win)."""
    return bool(p["n"]) and p["diff_ci"][0] > 0


def _verdict(ok: bool, have_data: bool) -> str:
    return NO_DATA if not have_data else ("reproduced" if ok else "not reproduced")


def _median_success(report: dict, **match) -> float:
    runs = _runs(report, **match)
    return float(np.median([r["eval_success_rate"] for r in runs])) if runs else float("nan")


def _claim_faster(report: dict, modes: list[str], degrees: list[int]) -> tuple[str, str, str]:
    """1. BPM learns faster (area under the learning curve) and with lower variance, in every mode."""
    parts, ok, complete = [], True, bool(modes)
    for mode in modes:
        p = paired(report, "bpm", BASELINE, "auc", mode=mode)
        if not p["n"]:
            complete = False
            parts.append(f"{mode}: {NO_DATA}")
            continue
        finals = {
            m: [r["eval_success_rate"] for r in _runs(report, method=m, mode=mode)] for m in ("bpm", BASELINE)
        }
        vb, vd = float(np.std(finals["bpm"])), float(np.std(finals[BASELINE]))
        ok &= clearly_above(p) and vb <= vd
        parts.append(f"{mode}: AUC {_fmt_pair(p, 'bpm', BASELINE)}; final-success std {vb:.2f} vs {vd:.2f}")
    return (
        "1. BPM learns faster (AUC), with lower variance, than DDPG fine-tuning, in every mode",
        "<br>".join(parts) or NO_DATA,
        _verdict(ok, complete),
    )


def _claim_drops(report: dict, modes: list[str], degrees: list[int]) -> tuple[str, str, str]:
    """2. Success drops from 1 to 4 faulty joints."""
    parts, ok, seen = [], True, False
    for mode in modes:
        s = [_median_success(report, method="bpm", mode=mode, degree=d) for d in degrees]
        parts.append(
            f"{mode}: "
            + ", ".join(f"{d}→{NO_DATA if np.isnan(v) else f'{v:.2f}'}" for d, v in zip(degrees, s))
        )
        if not np.isnan(s[0]) and not np.isnan(s[-1]):
            seen = True
            ok &= s[0] >= s[-1]
    return (
        "2. BPM's success drops as the degree grows",
        "; ".join(parts) or NO_DATA,
        _verdict(ok, seen and len(degrees) > 1),
    )


def _claim_imprecise_hardest(report: dict, modes: list[str], degrees: list[int]) -> tuple[str, str, str]:
    """3. Imprecision is the hardest mode for BPM."""
    per_mode = {m: _median_success(report, method="bpm", mode=m) for m in modes}
    known = {m: v for m, v in per_mode.items() if not np.isnan(v)}
    ok = "imprecise" in known and known["imprecise"] <= min(known.values())
    return (
        "3. imprecise is BPM's hardest mode",
        ", ".join(f"{m} {v:.2f}" for m, v in known.items()) or NO_DATA,
        _verdict(ok, "imprecise" in known and len(known) > 1),
    )


def _claim_filter(report: dict, modes: list[str], degrees: list[int]) -> tuple[str, str, str]:
    """4. BPM ≥ BPM without filter ≥ the baseline."""
    p1, p2 = paired(report, "bpm", "bpm-nofilter", "final"), paired(report, "bpm-nofilter", BASELINE, "final")
    ok = p1["n"] and p2["n"] and p1["a_median"] >= p1["b_median"] and p2["a_median"] >= p2["b_median"]
    return (
        "4. BPM ≥ BPM without filter ≥ DDPG fine-tuning (paired final success)",
        f"{_fmt_pair(p1, 'bpm', 'bpm-nofilter')}<br>{_fmt_pair(p2, 'bpm-nofilter', BASELINE)}",
        _verdict(bool(ok), bool(p1["n"] and p2["n"])),
    )


CLAIMS = (_claim_faster, _claim_drops, _claim_imprecise_hardest, _claim_filter)  # the paper's, in order


def claims_table(report: dict) -> str:
    """The paper's claims, then the must-reach targets, every method against fine-tuning, the cost."""
    modes = sorted({r["mode"] for r in report["runs"]})
    degrees = sorted({r["degree"] for r in report["runs"]})
    lines = ["| claim | our numbers | verdict |", "|---|---|---|"]
    lines += [f"| {c} | {n} | {v} |" for c, n, v in (claim(report, modes, degrees) for claim in CLAIMS)]
    lines += [
        "",
        targets_table(report),
        "",
        comparisons_table(report),
        cost_line(report),
        solver_error_line(report),
        source_line(report),
    ]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Target:
    """One must-reach target: method `a` against method `b` on a metric (METRICS), paired per cell.

    rule "median_at_least": median(a) ≥ factor × median(b); "ci_above": the paired difference's 95 %
    bootstrap interval lies above zero. `per_mode` states it once per fault mode; `degree` restricts
    it to that many faulty joints."""

    statement: str
    a: str
    b: str
    metric: str
    rule: str
    factor: float = 1.0
    per_mode: bool = False
    degree: int | None = None


TARGETS: tuple[Target, ...] = (
    Target("degree 1, {mode}: BPM after 10 ≥ 0.9 × oracle", "bpm", "oracle", "after10",
           "median_at_least", factor=0.9, per_mode=True, degree=1),
    Target("BPM ≥ ddpg-finetune-library (paired median final success)", "bpm", "ddpg-finetune-library",
           "final", "median_at_least"),
    Target("ddpg-finetune-library ≥ ddpg-finetune (paired median final success)", "ddpg-finetune-library",
           BASELINE, "final", "median_at_least"),
    Target("{mode}: BPM's AUC above fine-tuning's", "bpm", BASELINE, "auc", "ci_above", per_mode=True),
    Target("BPM ≥ BPM without filter (paired median final success)", "bpm", "bpm-nofilter", "final",
           "median_at_least"),
)  # fmt: skip


def _target_row(target: Target, p: dict, mode: str | None) -> tuple[str, str, str]:
    statement = target.statement.format(mode=mode)
    if target.rule == "ci_above":
        lo, hi = p["diff_ci"]
        numbers = f"diff {p['diff_mean']:+.2f} [95% CI {lo:+.2f}, {hi:+.2f}], n={p['n']}"
        return statement, numbers, "met" if clearly_above(p) else "missed"
    bar = target.factor * p["b_median"]
    scaled = f"{target.factor:g} × {p['b_median']:.2f} = {bar:.2f}" if target.factor != 1 else f"{bar:.2f}"
    numbers = f"{p['a_median']:.2f} vs {scaled}, n={p['n']}"
    return statement, numbers, "met" if p["a_median"] >= bar else "missed"


def targets_table(report: dict) -> str:
    """The must-reach targets (TARGETS), each on the cells both of its methods ran."""
    modes = sorted({r["mode"] for r in report["runs"]})
    rows = []
    for target in TARGETS:
        for mode in modes if target.per_mode else [None]:
            match = {k: v for k, v in (("mode", mode), ("degree", target.degree)) if v is not None}
            p = paired(report, target.a, target.b, target.metric, **match)
            if p["n"]:
                rows.append(_target_row(target, p, mode))
    lines = ["| target | numbers | |", "|---|---|---|"] + [f"| {t} | {n} | {v} |" for t, n, v in rows]
    return "\n".join(lines) if rows else NO_DATA


def comparisons_table(report: dict) -> str:
    """Every method against DDPG fine-tuning on every metric (paired, mean with bootstrap CI)."""
    methods = [m for m in report["config"].get("methods", []) if m != BASELINE]
    lines = [
        "| method vs ddpg-finetune | final success | AUC | after 5 | after 10 | episodes to first success |",
        "|---|---|---|---|---|---|",
    ]
    for m in methods:
        cells = []
        for metric in ("final", "auc", "after5", "after10", "to_success"):
            p = paired(report, m, BASELINE, metric)
            cells.append(
                NO_DATA
                if not p["n"]
                else f"{p['a_mean']:.2f} vs {p['b_mean']:.2f}, {p['diff_mean']:+.2f} "
                f"[{p['diff_ci'][0]:+.2f}, {p['diff_ci'][1]:+.2f}]"
            )
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def source_line(report: dict) -> str:
    """Which commit made the runs (several only where a resume was told `--allow-mixed`)."""
    counts: dict[str, int] = {}
    for r in report["runs"]:
        name = f"{str(r.get('commit'))[:10]}{' (dirty)' if r.get('dirty') else ''}"
        counts[name] = counts.get(name, 0) + 1
    if not counts:
        return ""
    listed = ", ".join(f"{c} ({n} run{'s' * (n != 1)})" for c, n in sorted(counts.items()))
    return f"\n\nRuns by commit: {listed}."


def cost_line(report: dict) -> str:
    lib = report["config"].get("library") or {}
    runs = [r for r in report["runs"] if not has_solver_errors(r)]
    wall = {
        m: float(np.mean([r.get("wall_s", np.nan) for r in _runs(report, method=m)]))
        for m in sorted({r["method"] for r in runs})
    }
    text = "\n\nCost: mean wall time per run (s): " + ", ".join(
        f"{m} {w:.0f}" for m, w in wall.items() if not np.isnan(w)
    )
    if lib:
        text += (
            f"; the prior library ({lib.get('priors')} priors × {lib.get('prior_steps')} steps) took "
            f"{lib.get('pretraining_s', 0):.0f} s of pretraining, paid once for every library method"
        )
    return text + "."
