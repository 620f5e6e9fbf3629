"""The DDPG baselines of the paper: fine-tuning π0 on the faulted arm, and learning from scratch."""
from __future__ import annotations

from bpm_control.learning.ddpg import DDPG, DDPGConfig


def ddpg_finetune(prior: DDPG, seed: int = 0, noise_sigma: float = 0.1, learning_starts: int = 200) -> DDPG:
    """π0 and its critic, continuing DDPG (with hindsight goals) on a fresh buffer."""
    config = DDPGConfig(**{**prior.config.__dict__, "noise_sigma": noise_sigma, "learning_starts": learning_starts,
                           "ensemble_size": 0, "buffer_size": 100_000,
                           "random_warmup": False})
    agent = DDPG(prior.obs_dim, prior.act_dim, config, seed)
    agent.load_state_dict(prior.state_dict(with_buffer=False))
    agent.state.steps, agent.state.episodes, agent.state.ensemble = 0, [], []
    return agent


def ddpg_scratch(obs_dim: int, act_dim: int, seed: int = 0, learning_starts: int = 200) -> DDPG:
    """A fresh DDPG (the same configuration as pretraining) on the faulted arm."""
    return DDPG(obs_dim, act_dim, DDPGConfig(learning_starts=learning_starts, ensemble_size=0, buffer_size=100_000), seed)
