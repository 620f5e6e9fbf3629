"""Evaluating a reach policy on fresh targets: success rate, final errors, DART contact counts."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from bpm_control.learning.common.episodes import episode_record
from bpm_control.learning.common.seeds import evaluation_episode_seed
from bpm_control.learning.tasks.layout import OBS
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.models import FaultSet


def evaluate(
    policy: Callable[[np.ndarray], np.ndarray],
    env: ReachEnv,
    episodes: int,
    seed: int = 0,
    faults: FaultSet | str | None = None,
    progress: bool = False,
    first: int = 0,
    reset_seed: Callable[[int], int] | None = None,
) -> dict:
    """Run `episodes` greedy episodes on fresh targets (episode indices from `first`, episode k reset
    with `reset_seed(k)`, by default `evaluation_episode_seed(seed, k)`) and summarise them, with the
    targets' positions."""
    if reset_seed is None:
        reset_seed = lambda k: evaluation_episode_seed(seed, k)  # noqa: E731
    records, targets = [], []
    options = {} if faults is None else {"faults": faults}
    for k in tqdm(range(first, first + episodes), disable=not progress, desc="evaluate", unit="ep"):
        obs, info = env.reset(seed=reset_seed(k), options=options if k == first else {})
        targets.append([round(float(x), 6) for x in OBS.target_position(obs)])
        ret, done = 0.0, False
        self_contacts = table_contacts = 0
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            ret += reward
            self_contacts += info["self_contacts"]
            table_contacts += info["table_contacts"]
            done = terminated or truncated
        records.append(
            episode_record(k, ret, info, self_contacts=self_contacts, table_contacts=table_contacts)
        )
    errors = np.array([r["position_error_m"] for r in records])
    return {
        "faults": str(env.faults),
        "episodes": records,
        "targets": targets,
        "success_rate": float(np.mean([r["success"] for r in records])),
        "median_position_error_m": float(np.median(errors)),
        "median_orientation_error_rad": float(np.median([r["orientation_error_rad"] for r in records])),
        "self_contacts": int(sum(r["self_contacts"] for r in records)),
        "table_contacts": int(sum(r["table_contacts"] for r in records)),
    }
