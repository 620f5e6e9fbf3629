"""The examples run, each with small settings (a smoke test: they are for people to read and copy)."""

import importlib.util
import json
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_api_example_sees_its_faults_and_touches_nothing():
    out = _load("api_under_fault").main(["--fault", "frozen:2+offset:5@30", "--seconds", "1.5"])
    assert out["contacts"] == 0 and out["most_past_a_stop_rad"] <= 1e-3
    assert "frozen:2" in out["believed"] and "offset:5@" in out["believed"]


def test_the_custom_campaign_example_writes_a_report_of_its_cells(tmp_path):
    argv = ["--out", str(tmp_path), "--episodes", "1", "--eval-episodes", "1", "--methods", "pi0"]
    report = _load("custom_campaign").main(argv)
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert len(on_disk["runs"]) == len(report["runs"]) == 2
    assert {r["faults"] for r in on_disk["runs"]} == {"offset:3@45", "frozen:6"}
    assert (tmp_path / "learning_curves.png").stat().st_size > 5000


def test_the_sb3_her_example_trains_and_evaluates():
    rate = _load("sb3_her_goal_env").main(["--steps", "120", "--eval-episodes", "1"])
    assert 0.0 <= rate <= 1.0
