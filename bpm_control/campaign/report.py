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
        out.append({"method": method, "mode": mode, "degree": degree, "n": len(values),
                    "success_median": float(med), "success_iqr": [float(q1), float(q3)]})
    return out


def make_report(config: dict, runs: list[dict]) -> dict:
    runs = sorted(runs, key=run_key)
    return {"version": REPORT_VERSION, "config": config, "runs": runs, "summary": summarise(runs)}


def load_report(path: Path) -> dict | None:
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{str(path)!r} is not a readable report: {exc}") from exc
