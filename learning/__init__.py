"""Learning: the Gymnasium reach env, DDPG, and (later) BPM and the baselines."""
import gymnasium as gym

from bpm_control.learning.bpm import BPM, BPMConfig
from bpm_control.learning.ddpg import DDPG, DDPGConfig
from bpm_control.learning.evaluation import evaluate
from bpm_control.learning.pretrained import load_pretrained
from bpm_control.learning.reach_env import ReachEnv

if "bpm_control/Reach-v0" not in gym.registry:
    gym.register(id="bpm_control/Reach-v0", entry_point="bpm_control.learning.reach_env:ReachEnv")

__all__ = ["ReachEnv", "DDPG", "DDPGConfig", "BPM", "BPMConfig", "evaluate", "load_pretrained"]
