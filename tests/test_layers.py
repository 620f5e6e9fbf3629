"""Layers import downward only: what each import loads (in a fresh interpreter)."""

import json
import subprocess
import sys

import pytest

HEAVY = ("dartpy", "torch", "matplotlib")

CASES = {
    "bpm_control": {"dartpy", "torch", "matplotlib"},
    "bpm_control.models": {"dartpy", "torch", "matplotlib"},
    "bpm_control.hardware": {"dartpy", "torch", "matplotlib"},
    "bpm_control.estimation": {"dartpy", "torch", "matplotlib"},
    "bpm_control.controllers": {"dartpy", "torch", "matplotlib"},
    "bpm_control.sim": {"torch", "matplotlib"},
    "bpm_control.learning": {"dartpy", "torch", "matplotlib"},  # names resolve lazily
    "bpm_control.learning.tasks.success": {"dartpy", "torch", "matplotlib"},
    "bpm_control.campaign.methods": {"dartpy", "torch", "matplotlib"},
}


def loaded_after(module: str) -> set[str]:
    code = (
        f"import sys, json; import {module}; "
        f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("module", sorted(CASES))
def test_import_loads_no_heavier_layer(module):
    assert not loaded_after(module) & CASES[module]


def test_sim_loads_dart_and_learning_loads_torch_when_used():
    assert "dartpy" in loaded_after("bpm_control.sim")
    assert "torch" in loaded_after("bpm_control.learning.ddpg")


def test_facade_resolves_arm_lazily():
    import bpm_control
    from bpm_control.models.arm import Arm

    assert bpm_control.Arm is Arm
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        bpm_control.nothing  # noqa: B018


# --- every import statement, function-local ones included --------------------------------------
import ast  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {
    "models": 0,
    "sim": 1,
    "hardware": 1,
    "estimation": 2,
    "controllers": 3,
    "learning": 4,
    "bpm_control": 5,
}
SIBLINGS = {"sim", "hardware"}  # the two plants: neither imports the other


def _imported_layer(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "bpm_control":
        return None
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else "bpm_control"


def _imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, module, at module level) of every absolute import in the file."""
    tree = ast.parse(path.read_text())
    top = {id(node) for node in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.lineno, node.module, id(node) in top))
    return out


def layer_violations() -> list[str]:
    bad = []
    for folder, rank in LAYERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            for line, module, _ in _imports(path):
                other = _imported_layer(module)
                if other is None:
                    continue
                if LAYERS[other] > rank or (folder in SIBLINGS and other in SIBLINGS and other != folder):
                    bad.append(
                        f"{path.relative_to(ROOT)}:{line} imports {module} (layer {other} above {folder})"
                    )
    root_init = ROOT / "bpm_control" / "__init__.py"  # every subpackage's import runs it: it imports none
    for line, module, at_top in _imports(root_init):
        if at_top and (module.startswith("bpm_control") or module == "gymnasium"):
            bad.append(f"bpm_control/__init__.py:{line} imports {module} at import time")
    return bad


def test_no_module_imports_a_higher_layer():
    assert layer_violations() == []


def test_the_layer_check_sees_a_function_local_upward_import(tmp_path, monkeypatch):
    probe = ROOT / "models" / "_layer_probe.py"
    probe.write_text("def f():\n    from bpm_control.learning import ReachEnv\n    return ReachEnv\n")
    try:
        assert layer_violations() == [
            "models/_layer_probe.py:2 imports bpm_control.learning (layer learning above models)"
        ]
    finally:
        probe.unlink()


def test_importing_models_loads_neither_gymnasium_nor_a_higher_layer():
    code = (
        "import sys, json; import bpm_control.models; "
        "print(json.dumps(sorted(m for m in sys.modules if m == 'gymnasium' or m.startswith("
        "('bpm_control.learning', 'bpm_control.controllers', 'bpm_control.estimation', 'bpm_control.sim')))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
