"""Render the results people read from a campaign report (a script; not a test).

    python scripts/render_results.py [--report docs/campaign/report.json] [--check]

Writes DIR/claims.md next to the report, docs/results.md and the README's results block, all from
the report alone. With --check nothing is written: it exits 1 naming each file that differs from
its rendering (what the test suite asks of the shipped files).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bpm_control.campaign.claims import claims_table
from bpm_control.campaign.results import readme_section, replace_section, results_page
from bpm_control.learning.common.files import atomic_write

ROOT = Path(__file__).resolve().parents[1]


def renderings(report_path: Path, readme: Path, results: Path) -> dict[Path, str]:
    """Each file and the text the report renders into it."""
    report = json.loads(report_path.read_text())
    return {
        report_path.parent / "claims.md": claims_table(report),
        results: results_page(report),
        readme: replace_section(readme.read_text(), readme_section(report)),
    }


def main() -> int:
    parser = argparse.ArgumentParser(formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--report", default=str(ROOT / "docs" / "campaign" / "report.json"))
    parser.add_argument("--readme", default=str(ROOT / "README.md"))
    parser.add_argument("--results", default=str(ROOT / "docs" / "results.md"))
    parser.add_argument("--check", action="store_true", help="write nothing; exit 1 if a file differs")
    args = parser.parse_args()
    out = renderings(Path(args.report), Path(args.readme), Path(args.results))
    stale = [path for path, text in out.items() if not path.exists() or path.read_text() != text]
    if args.check:
        for path in stale:
            print(f"{path} differs from its rendering", file=sys.stderr)
        return 1 if stale else 0
    for path in stale:
        atomic_write(path, lambda f, t=out[path]: f.write(t.encode()))
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
