"""Episode seeds: training, adaptation and evaluation episodes never share targets."""

from __future__ import annotations

TRAINING_STRIDE = 1_000_003  # a prime: seeds of different runs do not collide for < 1e6 episodes
EVALUATION_OFFSET = 10_000_000  # evaluation targets never coincide with training episodes' seeds
EVALUATION_STRIDE = 100_003
ORACLE_TRIAL_OFFSET = 777  # the oracle's "adaptation" episodes: other targets than its evaluation


def training_episode_seed(seed: int, episode: int) -> int:
    """The reset seed of episode `episode` of a learner seeded `seed`."""
    return seed * TRAINING_STRIDE + episode


def evaluation_episode_seed(seed: int, episode: int) -> int:
    """The reset seed of evaluation episode `episode` under seed `seed`."""
    return EVALUATION_OFFSET + seed * EVALUATION_STRIDE + episode
