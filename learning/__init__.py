"""Learning: the reach task (tasks/), shared pieces (common/), DDPG (+ HER) and π0 (ddpg/), BPM (bpm/),
the baselines (baselines/: DDPG fine-tune / scratch, IT&E, the fault-aware oracle).

Names resolve lazily: `import bpm_control.learning` loads neither torch nor the simulator until
one of them is used. Importing it registers the Gymnasium ids `bpm_control/Reach-v0` and
`bpm_control/ReachGoal-v0` (`gym.make("bpm_control.learning:bpm_control/Reach-v0")` imports it itself).
"""

from __future__ import annotations

import importlib
from typing import Any

from bpm_control.learning.tasks.registration import register_envs

register_envs()

_LAZY = {
    "ReachEnv": "bpm_control.learning.tasks.reach_env",
    "OBS": "bpm_control.learning.tasks.layout",
    "ObsLayout": "bpm_control.learning.tasks.layout",
    "DDPG": "bpm_control.learning.ddpg.ddpg",
    "DDPGConfig": "bpm_control.learning.ddpg.ddpg",
    "load_pretrained": "bpm_control.learning.ddpg.shipped",
    "BPM": "bpm_control.learning.bpm.bpm",
    "BPMConfig": "bpm_control.learning.bpm.config",
    "evaluate": "bpm_control.learning.common.evaluation",
}
__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bpm_control.learning' has no attribute {name!r}")
