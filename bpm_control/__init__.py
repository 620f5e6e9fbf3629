"""bpm_control: fault-tolerant reaching for a hyper-redundant arm with Bayesian Policy Morphing.

Public names: `bpm_control.Arm`; `bpm_control.models` (Command, Measurement, Plant, FaultSet, HOME);
`bpm_control.sim.DartPlant`; `bpm_control.estimation` (Camera, FaultEstimator, FaultBelief);
`bpm_control.controllers.QPController`; `bpm_control.learning` (ReachEnv, DDPG, BPM, load_pretrained;
importing it registers the Gymnasium env `bpm_control/Reach-v0`); `bpm_control.hardware.DynamixelPlant`.
This package has no side effects: every subpackage imports it first, so it imports none of them
(re-exports resolve lazily, loading neither the simulator nor torch nor Gymnasium).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"
__all__ = ["Arm"]

_LAZY = {"Arm": "bpm_control.models.arm"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bpm_control' has no attribute {name!r}")
