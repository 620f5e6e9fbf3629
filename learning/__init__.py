"""Learning: the Gymnasium reach env, DDPG (+ HER), BPM, the baselines (DDPG fine-tune / scratch, IT&E, oracle)."""
from bpm_control.learning.bpm import BPM, BPMConfig
from bpm_control.learning.ddpg import DDPG, DDPGConfig
from bpm_control.learning.evaluation import evaluate
from bpm_control.learning.pretrained import load_pretrained
from bpm_control.learning.reach_env import ReachEnv

__all__ = ["ReachEnv", "DDPG", "DDPGConfig", "BPM", "BPMConfig", "evaluate", "load_pretrained"]
