"""Packaging: compatible ranges in pyproject, one pinned environment in constraints.txt."""

from __future__ import annotations

import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    listed = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        listed += extra
    return [Requirement(text) for text in listed]


def _constraints() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version
    return pins


def test_no_dependency_is_pinned_to_one_version_and_each_has_an_upper_bound():
    for requirement in _requirements():
        operators = {spec.operator for spec in requirement.specifier}
        assert "==" not in operators, f"{requirement} pins one version; use a compatible range"
        assert "<" in operators, f"{requirement} has no upper bound"
        assert ">=" in operators, f"{requirement} has no lower bound"


def test_the_torch_cap_selects_the_cpu_2_13_wheel():
    (torch,) = [r for r in _requirements() if r.name == "torch"]
    assert torch.specifier.contains("2.13.0+cpu")
    assert not torch.specifier.contains("2.14.0")


def test_constraints_pin_every_dependency_inside_its_range():
    pins = _constraints()
    for requirement in _requirements():
        if requirement.name == "ray[default]" or canonicalize_name(requirement.name) == "ray":
            continue  # the optional cluster extra is not part of CI's environment
        name = canonicalize_name(requirement.name)
        assert name in pins, f"constraints.txt has no pin for {requirement.name}"
        assert requirement.specifier.contains(pins[name]), (
            f"constraints.txt pins {name}=={pins[name]}, outside pyproject's {requirement.specifier}"
        )


def test_readme_and_ci_install_with_the_constraints():
    command = 'pip install -c constraints.txt -e ".[dev]"'
    assert command in (ROOT / "README.md").read_text()
    assert command in (ROOT / ".ci" / "run").read_text()
