"""Episode seeds and the seed splits: training, adaptation and evaluation episodes never share targets.

Run seeds come in two disjoint splits. `dev` is every seed used to choose a setting (BPM's
defaults, the imprecise mode's bound, the estimator's thresholds); `test` is the shipped campaign's,
looked at once, after the settings are fixed. Seed 0 belongs to neither: π0 and the library priors
were pretrained with it (reset seeds 0..3,997 and 0..~60), so no run trains on their targets.
"""

from __future__ import annotations

from bpm_control.models.faults import MODES

TRAINING_STRIDE = 1_000_003  # a prime: seeds of different runs do not collide for < 1e6 episodes
EVALUATION_OFFSET = 10_000_000  # evaluation targets never coincide with training episodes' seeds
EVALUATION_STRIDE = 100_003
ORACLE_TRIAL_OFFSET = 777  # the demo's screening episodes: other targets than its evaluation
# a cell's evaluation targets: above every training seed of a run seed < 99,999 (≤ 1e11)
CELL_EVALUATION_OFFSET = 100_000_000_000
CELL_EVALUATION_EPISODES = 1_000  # at most this many evaluation episodes per cell
MAX_DEGREE = 7

SPLITS: dict[str, range] = {"dev": range(1, 1_000), "test": range(1_000, 2_000)}


def training_episode_seed(seed: int, episode: int) -> int:
    """The reset seed of episode `episode` of a learner seeded `seed`."""
    return seed * TRAINING_STRIDE + episode


def evaluation_episode_seed(seed: int, episode: int) -> int:
    """The reset seed of evaluation episode `episode` under seed `seed`."""
    return EVALUATION_OFFSET + seed * EVALUATION_STRIDE + episode


def cell_evaluation_seed(mode: str, degree: int, seed: int, episode: int) -> int:
    """The reset seed of evaluation episode `episode` of the campaign cell (mode, degree, seed): every
    cell its own targets, the same for every method in it, disjoint from every training episode."""
    if mode not in MODES or not 1 <= degree <= MAX_DEGREE or seed < 0:
        raise ValueError(f"no campaign cell ({mode!r}, degree {degree}, seed {seed})")
    if not 0 <= episode < CELL_EVALUATION_EPISODES:
        raise ValueError(f"evaluation episode {episode} outside 0..{CELL_EVALUATION_EPISODES - 1}")
    cell = (seed * (MAX_DEGREE + 1) + degree) * len(MODES) + MODES.index(mode)
    return CELL_EVALUATION_OFFSET + cell * CELL_EVALUATION_EPISODES + episode


def split_seeds(split: str, count: int) -> list[int]:
    """The first `count` run seeds of `split` ("dev" or "test")."""
    if split not in SPLITS:
        raise ValueError(f"unknown seed split {split!r}; expected one of {', '.join(SPLITS)}")
    seeds = SPLITS[split]
    if not 1 <= count <= len(seeds):
        raise ValueError(f"the {split} split holds {len(seeds)} seeds, not {count}")
    return list(seeds[:count])
