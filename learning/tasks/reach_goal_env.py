"""The reach task as a goal-conditioned env (`bpm_control/ReachGoal-v0`): a Dict observation and a
vectorised `compute_reward`, so that hindsight-goal replay (Stable-Baselines3's HerReplayBuffer with
its DDPG / SAC / TD3) trains it without a wrapper.

    observation:   encoders q (8), hand position (3), hand quaternion xyzw (4) — nothing target-dependent
    achieved_goal: hand position (3), tilt of the approach axis from straight down (rad)
    desired_goal:  target (3), 0 (straight down)
    reward:        −(‖Δposition‖ + w · |Δtilt|) of the goals, `compute_reward`'s (the hand as the camera
                   sees it; `info["is_success"]` is judged on the plant's pose, as in ReachEnv)

The tilt is part of the goal because HerReplayBuffer does not keep info dicts by default: the
reward must follow from the goals alone. A relabelled goal asks for the tilt the arm reached then.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from bpm_control.learning.tasks.layout import OBS
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.learning.tasks.success import orientation_error, reach_reward


class ReachGoalEnv(gym.Env):
    """ReachEnv's physics and controller behind the goal-env conventions (no termination on success:
    episodes run their 50 steps, as goal-conditioned benchmarks do)."""

    metadata = ReachEnv.metadata

    def __init__(
        self, faults=None, seed: int | None = None, render_mode: str | None = None, **config: Any
    ) -> None:
        config.setdefault("terminate_on_success", False)
        self.reach = ReachEnv(faults=faults, seed=seed, render_mode=render_mode, **config)
        self.render_mode = render_mode
        low, high = self.reach.observation_space.low, self.reach.observation_space.high
        parts = (OBS.q, OBS.hand, OBS.quaternion)
        box = lambda lo, hi: gym.spaces.Box(np.asarray(lo), np.asarray(hi), dtype=np.float32)  # noqa: E731
        tilt = (0.0, np.pi)  # the approach axis's angle from straight down
        self.observation_space = gym.spaces.Dict(
            {
                "observation": box(
                    np.concatenate([low[p] for p in parts]), np.concatenate([high[p] for p in parts])
                ),
                "achieved_goal": box(np.r_[low[OBS.hand], tilt[0]], np.r_[high[OBS.hand], tilt[1]]),
                "desired_goal": box(np.r_[low[OBS.target], tilt[0]], np.r_[high[OBS.target], tilt[1]]),
            }
        )
        self.action_space = self.reach.action_space

    def _split(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        tilt = orientation_error(flat[OBS.quaternion])
        return {
            "observation": np.concatenate([flat[OBS.q], flat[OBS.hand], flat[OBS.quaternion]]).astype(
                np.float32
            ),
            "achieved_goal": np.r_[flat[OBS.hand], tilt].astype(np.float32),
            "desired_goal": np.r_[flat[OBS.target], 0.0].astype(np.float32),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        flat, info = self.reach.reset(seed=seed, options=options)
        return self._split(flat), info

    def step(self, action: np.ndarray):
        flat, _, terminated, truncated, info = self.reach.step(action)
        obs = self._split(flat)
        reward = self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        return obs, float(reward), terminated, truncated, info

    def compute_reward(
        self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
    ) -> np.ndarray | float:
        """The reward for (batches of) achieved / desired goals (`info` is not needed)."""
        achieved, desired = np.asarray(achieved_goal, float), np.asarray(desired_goal, float)
        distance = np.linalg.norm(achieved[..., :3] - desired[..., :3], axis=-1)
        tilt = np.abs(achieved[..., 3] - desired[..., 3])
        reward = reach_reward(distance, tilt, self.reach.config.orientation_weight)
        return float(reward) if np.ndim(reward) == 0 else reward.astype(np.float32)

    def render(self) -> np.ndarray | None:
        """render_mode="rgb_array": ReachEnv's picture of the arm, the target and the object."""
        return self.reach.render()

    def close(self) -> None:
        self.reach.close()
