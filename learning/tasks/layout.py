"""The reach observation's layout, in one place: every reader slices through `OBS`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from bpm_control.models.plant import NQ

if TYPE_CHECKING:
    from bpm_control.models.arm import Arm

REACH_SLACK_M = 0.05  # beyond the arm's reach in the hand's and the target's bounds (camera noise)
GRIPPER_SLACK_M = 0.005  # beyond the gripper's stops (its hard stops give a little)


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

    def bounds(self, arm: Arm) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of every observation entry that the arm's geometry bounds: an encoder reads
        its link's angle (within the link's stops) minus an offset within ±π; the gripper its
        opening; the hand (and a target it can reach) lies within the arm's reach of its first
        joint, widened by `REACH_SLACK_M` for the camera's noise; a unit quaternion's entries
        within ±1."""
        model = arm.model
        shoulder = model.jointPlacements[1].translation
        ee = model.frames[model.getFrameId(arm.ee_frame)]
        chain, j = [], ee.parentJoint
        while j > 1:
            chain.append(j)
            j = model.parents[j]
        reach = sum(float(np.linalg.norm(model.jointPlacements[j].translation)) for j in chain)
        reach += float(np.linalg.norm(ee.placement.translation)) + REACH_SLACK_M
        low, high = np.empty(self.size), np.empty(self.size)
        low[self.q], high[self.q] = arm.lower - np.pi, arm.upper + np.pi
        low[self.nq - 1], high[self.nq - 1] = arm.lower[-1] - GRIPPER_SLACK_M, arm.upper[-1] + GRIPPER_SLACK_M
        for part in (self.hand, self.target):
            low[part], high[part] = shoulder - reach, shoulder + reach
        low[self.quaternion], high[self.quaternion] = -1.0, 1.0
        low[self.target_offset], high[self.target_offset] = -2 * reach, 2 * reach
        return low.astype(np.float32), high.astype(np.float32)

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
