"""The Gymnasium ids of the reach task, registered on import of `bpm_control.learning` (the env
modules themselves load on `gymnasium.make`)."""

from __future__ import annotations

import gymnasium as gym

from bpm_control.learning.tasks.success import EPISODE_STEPS

ENVS = {
    "bpm_control/Reach-v0": "bpm_control.learning.tasks.reach_env:ReachEnv",
    # Dict observation + compute_reward, for HER
    "bpm_control/ReachGoal-v0": "bpm_control.learning.tasks.reach_goal_env:ReachGoalEnv",
}


def register_envs() -> None:
    """Register every id not registered yet (idempotent). The episode limit has one source: the
    spec's `max_episode_steps` (`gym.make(..., max_episode_steps=N)` overrides it) through
    Gymnasium's TimeLimit; the env made this way keeps no limit of its own (`max_steps=None`)."""
    for env_id, entry_point in ENVS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point=entry_point,
                max_episode_steps=EPISODE_STEPS,
                kwargs={"max_steps": None},
            )
