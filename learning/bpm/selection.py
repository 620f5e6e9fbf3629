"""Multiple representations (the paper's eq. 3, Bayesian Policy Reuse): after the first episode(s)
on the changed arm, the prior whose critic best explains what was seen — β's mass — becomes the
representation the learner restarts from. BPM and ddpg-finetune-library use this one rule."""

from __future__ import annotations

import numpy as np
import torch

from bpm_control.learning.bpm.belief import MemberBelief
from bpm_control.learning.bpm.config import BPMConfig
from bpm_control.learning.bpm.ensemble import BehaviourEnsemble


def make_belief(
    k: int, config: BPMConfig, episode_steps: int, initial: np.ndarray | None = None
) -> MemberBelief:
    """β over k members (uniform unless `initial` is given) with `config`'s likelihood settings."""
    return MemberBelief(
        k,
        config.temperature,
        config.beta_floor,
        config.outlier_z,
        config.sigma_decay,
        episode_steps,
        config.max_log_odds,
        config.episode_cap,
        initial,
    )


def transitions_batch(transitions: list[tuple]) -> tuple[torch.Tensor, ...]:
    """(obs, action, reward, next_obs, terminated) tuples → stacked float tensors."""
    obs, act, rew, next_obs, done = zip(*transitions)
    as_t = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float32))  # noqa: E731
    return (
        as_t(obs),
        as_t(act),
        as_t(rew)[:, None],
        as_t(next_obs),
        as_t(np.asarray(done, dtype=np.float32))[:, None],
    )


def episode_residuals(ensemble: BehaviourEnsemble, transitions: list[tuple], td_steps: int) -> np.ndarray:
    """The residuals β's likelihood uses for one episode's transitions (in order): [K, T]."""
    batch = transitions_batch(transitions)
    if td_steps == 1:
        return ensemble.residuals(*batch).numpy()
    return ensemble.n_step_residuals(*batch, td_steps).numpy()


def member_posterior(
    ensemble: BehaviourEnsemble, episodes: list[list[tuple]], config: BPMConfig, episode_steps: int
) -> np.ndarray:
    """β after folding each episode's residuals (in turn) into a uniform prior."""
    belief = make_belief(ensemble.k, config, episode_steps)
    for transitions in episodes:
        belief.update(episode_residuals(ensemble, transitions, config.td_steps))
    return belief.beta


def select_prior(beta: np.ndarray, threshold: float) -> int | None:
    """The member (≠ 0, π0) to restart from, or None when no prior has β ≥ threshold over π0."""
    best = int(np.argmax(beta))
    return best if best != 0 and beta[best] >= threshold else None
