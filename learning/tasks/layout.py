"""The reach observation's layout, in one place: every reader slices through `OBS`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bpm_control.models.plant import NQ


@dataclass(frozen=True)
class ObsLayout:
    """encoders q (nq) | observed hand position (3) | hand quaternion xyzw (4) | target (3) |
    target − hand (3)."""

    nq: int = NQ

    @property
    def q(self) -> slice:
        return slice(0, self.nq)

    @property
    def hand(self) -> slice:
        return slice(self.nq, self.nq + 3)

    @property
    def quaternion(self) -> slice:
        return slice(self.nq + 3, self.nq + 7)

    @property
    def target(self) -> slice:
        return slice(self.nq + 7, self.nq + 10)

    @property
    def target_offset(self) -> slice:
        return slice(self.nq + 10, self.nq + 13)

    @property
    def size(self) -> int:
        return self.nq + 13

    def build(
        self, q: np.ndarray, hand: np.ndarray, quaternion: np.ndarray, target: np.ndarray
    ) -> np.ndarray:
        """One observation (float32)."""
        return np.concatenate([q, hand, quaternion, target, target - hand]).astype(np.float32)

    def with_target(self, obs: np.ndarray, target: np.ndarray) -> np.ndarray:
        """A copy of `obs` aimed at another target (hindsight relabelling)."""
        out = obs.copy()
        out[self.target] = target
        out[self.target_offset] = target - out[self.hand]
        return out

    def joints(self, obs: np.ndarray) -> np.ndarray:
        return obs[self.q].astype(float)

    def hand_position(self, obs: np.ndarray) -> np.ndarray:
        return obs[self.hand].astype(float)

    def hand_quaternion(self, obs: np.ndarray) -> np.ndarray:
        return obs[self.quaternion].astype(float)

    def target_position(self, obs: np.ndarray) -> np.ndarray:
        return obs[self.target].astype(float)


OBS = ObsLayout()
