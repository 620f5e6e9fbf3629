"""The paper's claims, the must-reach targets and the headline comparisons, as data, judged by one
rule against a report (DIR/claims.md).

One rule for every verdict. A comparison is a paired difference per campaign cell (mode, degree,
seed: the same joints and evaluation targets for every method in it) or a statistic of such cells;
its 95 % percentile bootstrap interval resamples run seeds with replacement, each drawn seed bringing
all its cells (cells of one seed share its draws, so they are not independent). "above" means the
interval lies above zero, "below" under it; anything else is a tie. A claim that something drops
(success with the degree) is a slope whose interval lies below zero.

The claims are computed on the informative cells only, chosen from the π0 and oracle runs alone
(before any other method is looked at): a cell where π0 without adaptation already succeeds on every
evaluation target, or where the oracle (told the faults) succeeds on none, cannot tell methods
apart; those cells are listed apart. Every claim is stated for `bpm` (the paper's Algorithm 1) and
for `bpm-model` (BPM with the model candidate).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

BASELINE = "ddpg-finetune"
BPM_VARIANTS = ("bpm", "bpm-model")  # every claim is stated for each
NO_DATA = "no data"
BOOTSTRAP_DRAWS = 2_000
BOOTSTRAP_SEED = 0
LEVEL = 0.95
ZERO = 1e-9
Cell = tuple[str, int, int]  # (mode, degree, seed)


# --- the runs and their metrics -----------------------------------------------------------------
def has_solver_errors(run: dict) -> bool:
    """A run in which the QP backend raised: its numbers measure a broken solver, not the method."""
    return run.get("controller", {}).get("solver_errors", 0) > 0


def cell_of(run: dict) -> Cell:
    return (run["mode"], run["degree"], run["seed"])


def _runs(report: dict, cells: set[Cell] | None = None, **match) -> list[dict]:
    """The runs matching `match` (in `cells` when given), runs with solver errors left out."""
    return [
        r
        for r in report["runs"]
        if all(r[k] == v for k, v in match.items())
        and not has_solver_errors(r)
        and (cells is None or cell_of(r) in cells)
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
METRIC_NAMES = {"final": "final success", "auc": "AUC", "to_success": "episodes to first success"}


def metric_by_cell(report: dict, method: str, metric: str, cells: set[Cell] | None = None, **match):
    """{cell: the method's metric there}."""
    budget = int(report["config"].get("episodes", 20))
    return {cell_of(r): METRICS[metric](r, budget) for r in _runs(report, cells, method=method, **match)}


# --- the one rule ---------------------------------------------------------------------------------
def _percentiles(draws: np.ndarray) -> tuple[float, float]:
    lo, hi = np.percentile(draws, [100 * (1 - LEVEL) / 2, 100 * (1 + LEVEL) / 2])
    return float(lo), float(hi)


def bootstrap_ci(values: np.ndarray, statistic=np.mean) -> tuple[float, float]:
    """Percentile bootstrap interval of `statistic` over independent values (seeded: the same data
    give the same interval)."""
    values = np.asarray(values, float)
    if len(values) == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    return _percentiles(
        statistic(values[rng.integers(0, len(values), (BOOTSTRAP_DRAWS, len(values)))], axis=1)
    )


def cluster_mean_ci(values: np.ndarray, clusters: np.ndarray) -> tuple[float, float]:
    """Bootstrap interval of the mean of `values`, resampling whole clusters (run seeds). With one
    value per cluster it is `bootstrap_ci`'s (the same draws)."""
    values, clusters = np.asarray(values, float), np.asarray(clusters)
    if len(values) == 0:
        return float("nan"), float("nan")
    ids, inverse = np.unique(clusters, return_inverse=True)
    sums, counts = np.bincount(inverse, values), np.bincount(inverse).astype(float)
    pick = np.random.default_rng(BOOTSTRAP_SEED).integers(0, len(ids), (BOOTSTRAP_DRAWS, len(ids)))
    return _percentiles(sums[pick].sum(axis=1) / counts[pick].sum(axis=1))


def cluster_statistic_ci(
    clusters: np.ndarray, statistic: Callable[[np.ndarray], float]
) -> tuple[float, float]:
    """Bootstrap interval of `statistic(indices)` (any statistic of the selected items), resampling
    whole clusters."""
    clusters = np.asarray(clusters)
    ids = np.unique(clusters)
    members = [np.flatnonzero(clusters == c) for c in ids]
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    draws = [
        statistic(np.concatenate([members[i] for i in rng.integers(0, len(ids), len(ids))]))
        for _ in range(BOOTSTRAP_DRAWS)
    ]
    finite = np.array([d for d in draws if np.isfinite(d)])
    return _percentiles(finite) if len(finite) else (float("nan"), float("nan"))


def verdict(ci: tuple[float, float]) -> str:
    """The one rule: "above" / "below" when the interval excludes zero on that side, else "tie"
    (rounding error in a fitted slope or a mean is no difference: within ZERO of zero is zero)."""
    lo, hi = ci
    return "above" if lo > ZERO else "below" if hi < -ZERO else "tie"


def paired(
    report: dict, a: str, b: str, metric: str, cells: set[Cell] | None = None, factor: float = 1.0, **match
) -> dict:
    """Per cell both methods ran: a's metric, b's, and the difference a − factor·b, its mean, the
    seed-clustered interval and the verdict."""
    va_by, vb_by = (metric_by_cell(report, m, metric, cells, **match) for m in (a, b))
    common = sorted(set(va_by) & set(vb_by))
    if not common:
        return {"n": 0}
    va, vb = np.array([va_by[c] for c in common]), np.array([vb_by[c] for c in common])
    diff = va - factor * vb
    ci = cluster_mean_ci(diff, np.array([c[2] for c in common]))
    sign = -1 if metric == "to_success" else 1  # fewer episodes to success is better
    return {
        "n": len(common),
        "seeds": len({c[2] for c in common}),
        "a_median": float(np.median(va)),
        "b_median": float(np.median(vb)),
        "a_mean": float(va.mean()),
        "b_mean": float(vb.mean()),
        "diff_mean": float(diff.mean()),
        "diff_ci": ci,
        "verdict": verdict(ci),
        "wins": int((sign * diff > 0).sum()),
        "ties": int((diff == 0).sum()),
        "losses": int((sign * diff < 0).sum()),
    }


def clearly_above(p: dict) -> bool:
    """a above b: the paired difference's interval lies above zero (a mean a hair above zero with an
    interval across it is a tie, not a win)."""
    return bool(p["n"]) and p["verdict"] == "above"


def _fmt_ci(ci: tuple[float, float]) -> str:
    return f"[95% CI {ci[0]:+.2f}, {ci[1]:+.2f}]"


def _fmt_pair(p: dict, a: str, b: str) -> str:
    if not p["n"]:
        return NO_DATA
    return (
        f"{a} {p['a_mean']:.2f} vs {b} {p['b_mean']:.2f} "
        f"(mean; medians {p['a_median']:.2f} / {p['b_median']:.2f}), "
        f"diff {p['diff_mean']:+.2f} {_fmt_ci(p['diff_ci'])}: {p['verdict']}, "
        f"W/T/L {p['wins']}/{p['ties']}/{p['losses']}, n={p['n']} cells of {p['seeds']} seeds"
    )


# --- which cells can tell methods apart -------------------------------------------------------------
def informative_cells(report: dict) -> tuple[set[Cell], list[Cell]]:
    """(the informative cells, the others), from the π0 and oracle runs alone: a cell is left out
    when π0 succeeds on every evaluation target or the oracle on none. A cell without a π0 or oracle
    run is kept (nothing says it is uninformative)."""
    pi0, oracle = (metric_by_cell(report, m, "final") for m in ("pi0", "oracle"))
    cells = {cell_of(r) for r in report["runs"]}
    out = sorted(c for c in cells if pi0.get(c, 0.0) >= 1.0 or oracle.get(c, 1.0) <= 0.0)
    return cells - set(out), out


def left_out_line(report: dict) -> str:
    _, out = informative_cells(report)
    if not out:
        return ""
    names = ", ".join(f"{m} d{d} s{s}" for m, d, s in out)
    return (
        f"\n\nLeft out of the claims as uninformative ({len(out)} cells: π0 alone succeeds on every "
        f"evaluation target, or the oracle on none): {names}."
    )


# --- the claims ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Claim:
    """One of the paper's claims, for a BPM variant `{bpm}`. kind "above": `{bpm}` above `b` on
    `metric` in every mode (and, with `lower_spread`, a lower standard deviation of final success
    across cells); "drops": `{bpm}`'s final success falls with the degree in every mode (slope below
    zero); "hardest": `{bpm}`'s success in `mode` below every other mode's (paired by degree and
    seed); "chain": `{bpm}` above `b` and `b` above `c` on `metric`."""

    statement: str
    kind: str
    b: str = BASELINE
    c: str = BASELINE
    metric: str = "final"
    lower_spread: bool = False
    mode: str = "imprecise"


CLAIMS: tuple[Claim, ...] = (
    Claim("1. {bpm} learns faster (AUC) than DDPG fine-tuning, with lower variance, in every mode",
          "above", metric="auc", lower_spread=True),
    Claim("2. {bpm}'s success drops as the degree grows, in every mode", "drops"),
    Claim("3. imprecise is {bpm}'s hardest mode", "hardest"),
    Claim("4. {bpm} above BPM without filter above DDPG fine-tuning (final success)", "chain",
          b="bpm-nofilter"),
)  # fmt: skip


def _modes(report: dict, cells: set[Cell]) -> list[str]:
    return sorted({c[0] for c in cells})


def _claim_above(report: dict, claim: Claim, a: str, cells: set[Cell]) -> tuple[str, bool, bool]:
    parts, ok, complete = [], True, True
    for mode in _modes(report, cells):
        p = paired(report, a, claim.b, claim.metric, cells, mode=mode)
        if not p["n"]:
            complete = False
            parts.append(f"{mode}: {NO_DATA}")
            continue
        text = f"{mode}: {METRIC_NAMES.get(claim.metric, claim.metric)} {_fmt_pair(p, a, claim.b)}"
        ok &= p["verdict"] == "above"
        if claim.lower_spread:
            spread = _spread_difference(report, a, claim.b, cells, mode)
            text += f"; final-success std difference {spread['diff']:+.2f} {_fmt_ci(spread['ci'])}"
            ok &= verdict(spread["ci"]) == "below"
        parts.append(text)
    return "<br>".join(parts), ok, complete and bool(parts)


def _spread_difference(report: dict, a: str, b: str, cells: set[Cell], mode: str) -> dict:
    """std over cells of a's final success minus b's, on the cells both ran, seed-clustered."""
    va_by, vb_by = (metric_by_cell(report, m, "final", cells, mode=mode) for m in (a, b))
    common = sorted(set(va_by) & set(vb_by))
    va, vb = np.array([va_by[c] for c in common]), np.array([vb_by[c] for c in common])

    def statistic(i: np.ndarray) -> float:
        return float(np.std(va[i]) - np.std(vb[i]))

    return {
        "diff": statistic(np.arange(len(common))),
        "ci": cluster_statistic_ci([c[2] for c in common], statistic),
    }


def degree_slope(report: dict, a: str, cells: set[Cell], mode: str) -> dict:
    """Least-squares slope of a's final success on the degree (per degree, in success per joint)
    across its cells in `mode`, with its seed-clustered interval."""
    by_cell = metric_by_cell(report, a, "final", cells, mode=mode)
    keys = sorted(by_cell)
    x, y = np.array([k[1] for k in keys], float), np.array([by_cell[k] for k in keys])

    def slope(i: np.ndarray) -> float:
        if np.ptp(x[i]) == 0:
            return float("nan")
        return float(np.polyfit(x[i], y[i], 1)[0])

    if len(keys) < 2 or np.ptp(x) == 0:
        return {"n": len(keys)}
    return {
        "n": len(keys),
        "slope": slope(np.arange(len(keys))),
        "ci": cluster_statistic_ci([k[2] for k in keys], slope),
    }


def _claim_drops(report: dict, claim: Claim, a: str, cells: set[Cell]) -> tuple[str, bool, bool]:
    parts, ok, complete = [], True, True
    for mode in _modes(report, cells):
        s = degree_slope(report, a, cells, mode)
        if "slope" not in s:
            complete = False
            parts.append(f"{mode}: {NO_DATA}")
            continue
        ok &= verdict(s["ci"]) == "below"
        parts.append(
            f"{mode}: slope {round(s['slope'], 9) + 0.0:+.3f} per joint {_fmt_ci(s['ci'])}, n={s['n']}"
        )
    return "; ".join(parts), ok, complete and bool(parts)


def _claim_hardest(report: dict, claim: Claim, a: str, cells: set[Cell]) -> tuple[str, bool, bool]:
    """a's success in each other mode minus in claim.mode, paired by (degree, seed)."""
    hard = {
        (d, s): v for (m, d, s), v in metric_by_cell(report, a, "final", cells).items() if m == claim.mode
    }
    parts, ok, complete = [], True, bool(hard)
    if not hard:
        return f"{claim.mode}: {NO_DATA}", False, False
    for mode in [m for m in _modes(report, cells) if m != claim.mode]:
        other = {(d, s): v for (m, d, s), v in metric_by_cell(report, a, "final", cells).items() if m == mode}
        common = sorted(set(hard) & set(other))
        if not common:
            complete = False
            parts.append(f"{mode}: {NO_DATA}")
            continue
        diff = np.array([other[k] - hard[k] for k in common])
        ci = cluster_mean_ci(diff, np.array([k[1] for k in common]))
        ok &= verdict(ci) == "above"
        parts.append(f"{mode} − {claim.mode} {diff.mean():+.2f} {_fmt_ci(ci)}, n={len(common)}")
    return "; ".join(parts), ok, complete and bool(parts)


def _claim_chain(report: dict, claim: Claim, a: str, cells: set[Cell]) -> tuple[str, bool, bool]:
    p1 = paired(report, a, claim.b, claim.metric, cells)
    p2 = paired(report, claim.b, claim.c, claim.metric, cells)
    ok = clearly_above(p1) and clearly_above(p2)
    return f"{_fmt_pair(p1, a, claim.b)}<br>{_fmt_pair(p2, claim.b, claim.c)}", ok, bool(p1["n"] and p2["n"])


JUDGES = {"above": _claim_above, "drops": _claim_drops, "hardest": _claim_hardest, "chain": _claim_chain}


def judge_claim(report: dict, claim: Claim, a: str, cells: set[Cell]) -> tuple[str, str, str]:
    """(statement, numbers, verdict) of `claim` for BPM variant `a` on `cells`."""
    numbers, ok, complete = JUDGES[claim.kind](report, claim, a, cells)
    statement = claim.statement.format(bpm=a)
    if not complete or not numbers:
        return statement, numbers or NO_DATA, NO_DATA
    return statement, numbers, "reproduced" if ok else "not reproduced"


# --- must-reach targets and the headline comparisons -------------------------------------------------
@dataclass(frozen=True)
class Target:
    """A must-reach target: `a` − factor·`b` on a metric, paired per cell; met when the one rule's
    verdict is `want` ("above", or "not below": above or a tie). `per_mode` states it once per mode;
    `degree` restricts it to that many faulty joints."""

    statement: str
    a: str
    b: str
    metric: str
    want: str
    factor: float = 1.0
    per_mode: bool = False
    degree: int | None = None


TARGETS: tuple[Target, ...] = (
    Target("degree 1, {mode}: BPM after 10 not below 0.9 × oracle", "bpm", "oracle", "after10",
           "not below", factor=0.9, per_mode=True, degree=1),
    Target("BPM not below ddpg-finetune-library (final success)", "bpm", "ddpg-finetune-library",
           "final", "not below"),
    Target("ddpg-finetune-library not below ddpg-finetune (final success)", "ddpg-finetune-library",
           BASELINE, "final", "not below"),
    Target("{mode}: BPM's AUC above fine-tuning's", "bpm", BASELINE, "auc", "above", per_mode=True),
    Target("{mode}: bpm-model's AUC above the model's alone", "bpm-model", "model", "auc", "above",
           per_mode=True),
    Target("BPM not below BPM without filter (final success)", "bpm", "bpm-nofilter", "final", "not below"),
)  # fmt: skip
HEADLINE: tuple[tuple[str, str], ...] = (
    ("bpm", BASELINE),
    ("bpm-model", "model"),
    ("bpm-model", BASELINE),
    ("bpm", "bpm-nofilter"),
)  # the comparisons reported per mode on AUC and final success


def met(target: Target, p: dict) -> bool:
    return p["verdict"] == "above" if target.want == "above" else p["verdict"] != "below"


def targets_table(report: dict) -> str:
    """The must-reach targets (TARGETS) on the informative cells both of their methods ran."""
    cells, _ = informative_cells(report)
    rows = []
    for target in TARGETS:
        for mode in _modes(report, cells) if target.per_mode else [None]:
            match = {k: v for k, v in (("mode", mode), ("degree", target.degree)) if v is not None}
            p = paired(report, target.a, target.b, target.metric, cells, target.factor, **match)
            if p["n"]:
                scale = f"{target.factor:g} × " if target.factor != 1 else ""
                numbers = (
                    f"{p['a_mean']:.2f} vs {scale}{p['b_mean']:.2f}: diff {p['diff_mean']:+.2f} "
                    f"{_fmt_ci(p['diff_ci'])}, n={p['n']}"
                )
                rows.append(
                    (target.statement.format(mode=mode), numbers, "met" if met(target, p) else "missed")
                )
    lines = ["| target | numbers | |", "|---|---|---|"] + [f"| {t} | {n} | {v} |" for t, n, v in rows]
    return "\n".join(lines) if rows else NO_DATA


def _fmt_cell(p: dict, with_verdict: bool) -> str:
    """One table cell of a paired comparison: the means, the mean difference and its interval (with
    `with_verdict`, the interval labelled, the verdict and n)."""
    if not p["n"]:
        return NO_DATA
    means = f"{p['a_mean']:.2f} vs {p['b_mean']:.2f}"
    if with_verdict:
        return f"{means}: {p['diff_mean']:+.2f} {_fmt_ci(p['diff_ci'])} {p['verdict']} (n={p['n']})"
    return f"{means}, {p['diff_mean']:+.2f} [{p['diff_ci'][0]:+.2f}, {p['diff_ci'][1]:+.2f}]"


def headline_table(report: dict) -> str:
    """HEADLINE's comparisons per mode on the informative cells: AUC and final success."""
    cells, _ = informative_cells(report)
    lines = ["| comparison | mode | AUC diff | final success diff |", "|---|---|---|---|"]
    for a, b in HEADLINE:
        for mode in _modes(report, cells):
            row = [_fmt_cell(paired(report, a, b, m, cells, mode=mode), True) for m in ("auc", "final")]
            lines.append(f"| {a} − {b} | {mode} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def comparisons_table(report: dict) -> str:
    """Every method against DDPG fine-tuning on every metric, on every cell (paired, seed-clustered)."""
    methods = [m for m in report["config"].get("methods", []) if m != BASELINE]
    lines = [
        "| method vs ddpg-finetune | final success | AUC | after 5 | after 10 | episodes to first success |",
        "|---|---|---|---|---|---|",
    ]
    for m in methods:
        metrics = ("final", "auc", "after5", "after10", "to_success")
        cells = [_fmt_cell(paired(report, m, BASELINE, metric), False) for metric in metrics]
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def claims_table(report: dict) -> str:
    """claims.md: the paper's claims for each BPM variant on the informative cells, the must-reach
    targets, the headline comparisons, every method against fine-tuning, the cost and the sources."""
    cells, _ = informative_cells(report)
    lines = ["| claim | our numbers | verdict |", "|---|---|---|"]
    for claim in CLAIMS:
        for a in BPM_VARIANTS:
            lines.append("| {} | {} | {} |".format(*judge_claim(report, claim, a, cells)))
    lines += [
        "",
        targets_table(report),
        "",
        headline_table(report),
        "",
        comparisons_table(report),
        cost_line(report),
        left_out_line(report),
        solver_error_line(report),
        source_line(report),
    ]
    return "\n".join(lines) + "\n"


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
