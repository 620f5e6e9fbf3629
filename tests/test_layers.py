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
    "bpm_control.controllers": {"dartpy", "torch", "matplotlib"},
    "bpm_control.sim": {"torch", "matplotlib"},
    "bpm_control.learning": {"dartpy", "torch", "matplotlib"},  # names resolve lazily
    "bpm_control.learning.tasks.success": {"dartpy", "torch", "matplotlib"},
    "bpm_control.campaign.methods": {"dartpy", "torch", "matplotlib"},
}


def loaded_after(module: str) -> set[str]:
    code = (f"import sys, json; import {module}; "
            f"print(json.dumps([m for m in {list(HEAVY)!r} if m in sys.modules]))")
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
