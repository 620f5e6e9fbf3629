"""bpm_control: fault-tolerant reaching for a hyper-redundant arm with Bayesian Policy Morphing.

Public names: `bpm_control.Arm`; `bpm_control.sim` (DartPlant, Command, Measurement, FaultSet);
`bpm_control.controllers.QPController`; `bpm_control.learning` (ReachEnv, DDPG, BPM,
load_pretrained); `bpm_control.hardware.DynamixelPlant`. Importing the package registers the
Gymnasium env `bpm_control/Reach-v0` (lazily: the env module loads on `gymnasium.make`).
"""
import gymnasium as gym

from bpm_control.models import Arm

if "bpm_control/Reach-v0" not in gym.registry:
    gym.register(id="bpm_control/Reach-v0", entry_point="bpm_control.learning.reach_env:ReachEnv")

__all__ = ["Arm"]
__version__ = "0.1.0"
