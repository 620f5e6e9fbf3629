"""The DDPG baselines: fine-tuning π0 on the faulted arm (the paper's), fine-tuning the library prior
that the first-episode evidence selects, and learning from scratch."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from bpm_control.learning.bpm import BehaviourEnsemble, BPMConfig, MemberInfo, member_posterior, select_prior
from bpm_control.learning.ddpg.ddpg import DDPG, DDPGConfig
from bpm_control.learning.tasks.success import EPISODE_STEPS

ADAPTATION_BUFFER = 100_000  # transitions: an adaptation run never fills more
ADAPTATION_LEARNING_STARTS = 200  # steps before the first update (four episodes)


def ddpg_finetune(
    prior: DDPG, seed: int = 0, noise_sigma: float = 0.1, learning_starts: int = ADAPTATION_LEARNING_STARTS
) -> DDPG:
    """π0 and its critic, continuing DDPG (with hindsight goals) on a fresh buffer."""
    return DDPG.warm_start(
        prior,
        seed,
        noise_sigma=noise_sigma,
        learning_starts=learning_starts,
        ensemble_size=0,
        buffer_size=ADAPTATION_BUFFER,
        random_warmup=False,
    )


def ddpg_scratch(
    obs_dim: int, act_dim: int, seed: int = 0, learning_starts: int = ADAPTATION_LEARNING_STARTS
) -> DDPG:
    """A fresh DDPG (the same configuration as pretraining) on the faulted arm."""
    return DDPG(
        obs_dim,
        act_dim,
        DDPGConfig(learning_starts=learning_starts, ensemble_size=0, buffer_size=ADAPTATION_BUFFER),
        seed,
    )


class LibraryFinetune:
    """DDPG fine-tuning that restarts from the library prior the first-episode evidence selects —
    the same rule (β over the same ensemble's critics, eq. 3) as BPM — so BPM's gain over it is the
    morphing, not the library."""

    def __init__(
        self,
        prior: DDPG,
        library: Sequence[DDPG],
        library_infos: Sequence[MemberInfo] | None = None,
        config: BPMConfig | None = None,
        seed: int = 0,
        episode_steps: int = EPISODE_STEPS,
    ) -> None:
        self.config = config or BPMConfig()
        self.priors = [prior, *library]
        infos = (
            list(library_infos)
            if library_infos is not None
            else [MemberInfo(f"prior-{i + 1}", "unknown") for i in range(len(library))]
        )
        self.ensemble = BehaviourEnsemble(
            self.priors, [MemberInfo("pi0", "none"), *infos], prior.config.gamma
        )
        self.seed, self.episode_steps = seed, episode_steps
        self.learner = ddpg_finetune(prior, seed, self.config.noise_sigma, self.config.learning_starts)
        self.selected: int | None = None
        self.beta: np.ndarray | None = None

    def learn(self, env: gym.Env, episodes: int, progress: bool = True) -> list[dict]:
        first = min(self.config.select_after, episodes)
        evidence: list[list[tuple]] = []
        for _ in range(first):
            self.learner.learn(env, episodes=1, progress=False)
            evidence.append(list(self.learner.last_episode))
        if first == self.config.select_after and len(self.priors) > 1:
            self.beta = member_posterior(self.ensemble, evidence, self.config, self.episode_steps)
            self.selected = select_prior(self.beta, self.config.select_threshold)
            if self.selected is not None:
                restarted = ddpg_finetune(
                    self.priors[self.selected],
                    self.seed,
                    self.config.noise_sigma,
                    self.config.learning_starts,
                )
                restarted.buffer, restarted.state = (
                    self.learner.buffer,
                    self.learner.state,
                )  # this arm's data stays
                restarted.rng = self.learner.rng
                self.learner = restarted
        if episodes > first:
            self.learner.learn(env, episodes=episodes - first, progress=progress)
        return self.learner.state.episodes

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.learner.act(obs)
