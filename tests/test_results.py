"""The results people read are rendered from report.json: README's block, docs/results.md, claims.md."""

import copy
import json
import subprocess
import sys
from pathlib import Path

import pytest

from bpm_control.campaign.claims import claims_table
from bpm_control.campaign.results import README_END, README_START, readme_section, replace_section

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "docs" / "campaign" / "report.json"


def test_the_shipped_results_are_the_rendering_of_the_shipped_report():
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "render_results.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(REPORT.read_text())
    assert (REPORT.parent / "claims.md").read_text() == claims_table(report)  # byte for byte
    assert readme_section(report) in (ROOT / "README.md").read_text()


def test_a_changed_run_changes_the_rendered_numbers_and_check_names_the_stale_files(tmp_path):
    report = json.loads(REPORT.read_text())
    changed = copy.deepcopy(report)
    for run in changed["runs"]:
        if run["method"] == "pi0" and run["mode"] == "frozen":
            run["eval_success_rate"] = 0.0
    assert readme_section(changed) != readme_section(report)
    assert "| pi0 | 0.00 / " in readme_section(changed)
    path = tmp_path / "report.json"
    path.write_text(json.dumps(changed))
    readme, results = tmp_path / "README.md", tmp_path / "results.md"
    readme.write_text(f"intro\n{README_START}\nold\n{README_END}\nrest\n")
    script = [sys.executable, str(ROOT / "scripts" / "render_results.py"), "--report", str(path)]
    script += ["--readme", str(readme), "--results", str(results)]
    check = subprocess.run([*script, "--check"], capture_output=True, text=True)
    assert (
        check.returncode == 1 and "README.md differs" in check.stderr and "claims.md differs" in check.stderr
    )
    assert subprocess.run(script, capture_output=True).returncode == 0
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("\nrest\n") and "| pi0 | 0.00 / " in text
    assert subprocess.run([*script, "--check"], capture_output=True).returncode == 0


def test_a_readme_without_the_results_block_is_refused():
    with pytest.raises(ValueError, match="no results block"):
        replace_section("# a README\n", "x")
