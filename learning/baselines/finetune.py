"""The DDPG baselines of the paper: fine-tuning π0 on the faulted arm, and learning from scratch."""
from __future__ import annotations

from bpm_control.learning.ddpg.ddpg import DDPG, DDPGConfig

ADAPTATION_BUFFER = 100_000  # transitions: an adaptation run never fills more
ADAPTATION_LEARNING_STARTS = 200  # steps before the first update (four episodes)


def ddpg_finetune(prior: DDPG, seed: int = 0, noise_sigma: float = 0.1,
                  learning_starts: int = ADAPTATION_LEARNING_STARTS) -> DDPG:
    """π0 and its critic, continuing DDPG (with hindsight goals) on a fresh buffer."""
    return DDPG.warm_start(prior, seed, noise_sigma=noise_sigma, learning_starts=learning_starts, ensemble_size=0,
                           buffer_size=ADAPTATION_BUFFER, random_warmup=False)


def ddpg_scratch(obs_dim: int, act_dim: int, seed: int = 0, learning_starts: int = ADAPTATION_LEARNING_STARTS) -> DDPG:
    """A fresh DDPG (the same configuration as pretraining) on the faulted arm."""
    return DDPG(obs_dim, act_dim, DDPGConfig(learning_starts=learning_starts, ensemble_size=0,
                                             buffer_size=ADAPTATION_BUFFER), seed)
