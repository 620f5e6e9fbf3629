"""A tiny goal-reaching task for checking the learner in CI time."""

import gymnasium as gym
import numpy as np


class PointMassReach(gym.Env):
    """A point in the unit square moves by 0.1·a per step toward a random goal; r = −distance."""

    def __init__(self, horizon: int = 20) -> None:
        self.observation_space = gym.spaces.Box(-2.0, 2.0, (4,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.horizon = horizon

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.p = self.np_random.uniform(-1, 1, 2)
        self.g = self.np_random.uniform(-1, 1, 2)
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        return np.r_[self.p, self.g - self.p].astype(np.float32)

    def step(self, action):
        self.p = np.clip(self.p + 0.1 * np.clip(action, -1, 1), -1.5, 1.5)
        self.t += 1
        d = float(np.linalg.norm(self.g - self.p))
        return (
            self._obs(),
            -d,
            False,
            self.t >= self.horizon,
            {"is_success": d < 0.05, "position_error_m": d, "orientation_error_rad": 0.0},
        )
