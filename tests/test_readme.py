"""The README's Python examples run as written, and its commands are the ones the package has."""

import re
from pathlib import Path

import pytest

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
EXAMPLES = re.findall(r"```python\n(.*?)```", README, re.S)


def test_the_readme_has_its_examples():
    assert len(EXAMPLES) >= 2


@pytest.mark.parametrize("index", range(len(EXAMPLES)))
def test_a_readme_example_runs(index, capsys):
    exec(compile(EXAMPLES[index], f"README example {index + 1}", "exec"), {})


def test_the_readme_names_only_commands_the_cli_has():
    import argparse

    from bpm_control.cli import build_parser

    parser = build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    named = set(re.findall(r"`bpm-control ([a-z]+)", README))
    assert named and named <= set(commands.choices), named - set(commands.choices)
    assert set(commands.choices) <= named  # and the table names every command


def test_the_readme_stays_short_and_complete():
    assert len(README.splitlines()) <= 150
    for needed in ('pip install -c constraints.txt -e ".[dev]"', "pytest -q", "bpm-control demo"):
        assert needed in README
    for doc in ("docs/design.md", "docs/hardware.md", "docs/experiments.md", "LICENSE", "CITATION.cff"):
        assert doc in README and (Path(__file__).resolve().parents[1] / doc).is_file()
