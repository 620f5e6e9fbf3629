"""DDPG with hindsight goals, its pretraining (π0 and faulted priors) and the shipped π0."""

from bpm_control.learning.ddpg.ddpg import DDPG, DDPGConfig

__all__ = ["DDPG", "DDPGConfig"]
