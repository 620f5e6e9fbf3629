"""The campaign report: report.json written atomically, with its JSON Schema."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np

from bpm_control.campaign.methods import METHOD_NAMES
from bpm_control.learning.common.files import atomic_write
from bpm_control.models.faults import MODES

REPORT_VERSION = 1


def schema() -> dict:
    """The report's JSON Schema, its method and mode enums from the registries."""
    out = json.loads((resources.files("bpm_control.campaign") / "report.schema.json").read_text())
    run = out["properties"]["runs"]["items"]["properties"]
    run["method"] = {"enum": list(METHOD_NAMES)}
    run["mode"] = {"enum": [*MODES, "none"]}
    return out


def write_json_atomic(obj: dict, path: Path) -> None:
    atomic_write(path, lambda f: f.write(json.dumps(obj, indent=1).encode()))


def run_key(run: dict) -> tuple:
    return (run["method"], run["mode"], run["degree"], run["seed"])


def summarise(runs: list[dict]) -> list[dict]:
    """Median and interquartile range of the evaluation success per method × mode × degree."""
    groups: dict[tuple, list[float]] = {}
    for run in runs:
        groups.setdefault((run["method"], run["mode"], run["degree"]), []).append(run["eval_success_rate"])
    out = []
    for (method, mode, degree), values in sorted(groups.items()):
        q1, med, q3 = np.percentile(values, [25, 50, 75])
        out.append(
            {
                "method": method,
                "mode": mode,
                "degree": degree,
                "n": len(values),
                "success_median": float(med),
                "success_iqr": [float(q1), float(q3)],
            }
        )
    return out


CONTROLLER_COUNTS = ("steps", "recoveries", "brakes", "solver_errors")


def controller_totals(runs: list[dict]) -> dict:
    """The controller steps of every run by outcome, and the runs in which the QP backend raised."""
    totals = {k: sum(r.get("controller", {}).get(k, 0) for r in runs) for k in CONTROLLER_COUNTS}
    totals["runs_with_solver_errors"] = sum(r.get("controller", {}).get("solver_errors", 0) > 0 for r in runs)
    return totals


def make_report(config: dict, runs: list[dict], provenance: dict | None = None) -> dict:
    """report.json: the settings, where it came from (`provenance`), the runs and their summaries."""
    runs = sorted(runs, key=run_key)
    return {
        "version": REPORT_VERSION,
        "config": config,
        "provenance": provenance or {},
        "runs": runs,
        "summary": summarise(runs),
        "controller": controller_totals(runs),
    }


RUN_FIELDS = {
    "method": str,
    "mode": str,
    "degree": int,
    "seed": int,
    "joints": list,
    "episodes": list,
    "eval_success_rate": (int, float),
}


def load_report(path: Path) -> dict | None:
    """The report at `path` (None if there is none); one error naming what is wrong with a damaged
    one, before a campaign resumes from it (the runtime check; the JSON Schema is for tools)."""
    if not path.exists():
        return None
    try:
        report = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{str(path)!r} is not a readable report: {exc}") from exc
    check_report(report, path)
    return report


def check_report(report: dict, path: Path) -> None:
    where = str(path)
    if not isinstance(report, dict) or report.get("version") != REPORT_VERSION:
        raise ValueError(f"{where!r} is not a version-{REPORT_VERSION} campaign report")
    if not isinstance(report.get("config"), dict) or not isinstance(report.get("runs"), list):
        raise ValueError(f"{where!r} lacks its config or its runs")
    for i, run in enumerate(report["runs"]):
        for name, kind in RUN_FIELDS.items():
            if (
                not isinstance(run, dict)
                or not isinstance(run.get(name), kind)
                or isinstance(run.get(name), bool)
            ):
                raise ValueError(
                    f"{where!r}: run {i} has no valid {name!r} "
                    f"({run.get(name) if isinstance(run, dict) else run!r})"
                )
        if run["method"] not in METHOD_NAMES:
            raise ValueError(f"{where!r}: run {i} has an unknown method {run['method']!r}")
        if not 0.0 <= run["eval_success_rate"] <= 1.0:
            raise ValueError(
                f"{where!r}: run {i} has eval_success_rate {run['eval_success_rate']} outside [0, 1]"
            )
