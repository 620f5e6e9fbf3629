"""The paper's four claims, checked against a report's numbers (DIR/claims.md)."""
from __future__ import annotations

import numpy as np

BASELINE = "ddpg-finetune"


def _runs(report: dict, **match) -> list[dict]:
    return [r for r in report["runs"] if all(r[k] == v for k, v in match.items())]


def _success(runs: list[dict]) -> float:
    return float(np.median([r["eval_success_rate"] for r in runs])) if runs else float("nan")


def _to_success(runs: list[dict], budget: int) -> float:
    """Mean episodes to the first success, counting a run that never succeeded as budget + 1."""
    return float(np.mean([r["episodes_to_success"] or budget + 1 for r in runs])) if runs else float("nan")


NO_DATA = "no data"


def _fmt(value: float) -> str:
    return NO_DATA if np.isnan(value) else f"{value:.2f}"


def _verdict(ok: bool, have_data: bool) -> str:
    if not have_data:
        return NO_DATA
    return "reproduced" if ok else "not reproduced"


def claims_table(report: dict) -> str:
    budget = int(report["config"].get("episodes", 20))
    modes = sorted({r["mode"] for r in report["runs"]})
    degrees = sorted({r["degree"] for r in report["runs"]})
    rows = []
    # 1. BPM learns faster and with lower variance than the baseline, in every mode
    parts, ok = [], True
    for mode in modes:
        b, d = _runs(report, method="bpm", mode=mode), _runs(report, method=BASELINE, mode=mode)
        if not b or not d:
            ok = False
            parts.append(f"{mode}: {NO_DATA}")
            continue
        tb, td = _to_success(b, budget), _to_success(d, budget)
        vb = float(np.std([r["eval_success_rate"] for r in b]))
        vd = float(np.std([r["eval_success_rate"] for r in d]))
        ok &= tb < td and vb <= vd
        parts.append(f"{mode}: episodes to success {tb:.1f} vs {td:.1f}, success std {vb:.2f} vs {vd:.2f}")
    complete = bool(modes) and all(NO_DATA not in p for p in parts)
    rows.append(("1. BPM learns faster, with lower variance, than DDPG fine-tuning", "; ".join(parts) or NO_DATA,
                 _verdict(ok, complete)))
    # 2. success drops from 1 to 4 faulty joints (frozen 2 may beat 1)
    parts, ok, seen = [], True, False
    for mode in modes:
        s = [_success(_runs(report, method="bpm", mode=mode, degree=d)) for d in degrees]
        parts.append(f"{mode}: " + ", ".join(f"{d}→{_fmt(v)}" for d, v in zip(degrees, s)))
        if not np.isnan(s[0]) and not np.isnan(s[-1]):
            seen = True
            ok &= s[0] >= s[-1]
    rows.append(("2. BPM's success drops as the degree grows", "; ".join(parts) or NO_DATA,
                 _verdict(ok, seen and len(degrees) > 1)))
    # 3. imprecision is the hardest mode for BPM
    per_mode = {m: _success(_runs(report, method="bpm", mode=m)) for m in modes}
    known = {m: v for m, v in per_mode.items() if not np.isnan(v)}
    ok = "imprecise" in known and known["imprecise"] <= min(known.values())
    rows.append(("3. imprecise is BPM's hardest mode", ", ".join(f"{m} {_fmt(v)}" for m, v in per_mode.items())
                 or NO_DATA, _verdict(ok, "imprecise" in known and len(known) > 1)))
    # 4. BPM ≥ BPM without filter ≥ baseline
    s = {m: _success(_runs(report, method=m)) for m in ("bpm", "bpm-nofilter", BASELINE)}
    ok = s["bpm"] >= s["bpm-nofilter"] >= s[BASELINE]
    rows.append(("4. BPM ≥ BPM without filter ≥ DDPG fine-tuning (final success)",
                 ", ".join(f"{m} {_fmt(v)}" for m, v in s.items()), _verdict(ok, not any(np.isnan(list(s.values()))))))
    lines = ["| claim | our numbers (median evaluation success unless said) | verdict |", "|---|---|---|"]
    lines += [f"| {c} | {n} | {verdict} |" for c, n, verdict in rows]
    return "\n".join(lines) + "\n"
