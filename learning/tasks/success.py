"""What counts as a reach: the success thresholds, the orientation error and the reward."""

from __future__ import annotations

import math

import numpy as np

SUCCESS_POSITION_M = 0.02  # final hand within 2 cm of the target ...
SUCCESS_ANGLE_DEG = 20.0  # ... and its approach axis within 20° of straight down
ORIENTATION_WEIGHT = 0.05  # w in r = −(position error + w · orientation error)
EPISODE_STEPS = 50  # policy steps per episode (2.5 s at 20 Hz)
GRASP_HEIGHT = 0.05  # target height of the grasp frame: 1 cm below the top of the 6 cm object
DOWN = np.array([0.0, 0.0, -1.0])


def orientation_error(quat_xyzw: np.ndarray) -> float:
    """Angle (rad) between the gripper's approach axis (its z axis) and straight down."""
    x, y, z, w = quat_xyzw
    approach = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
    return float(math.acos(np.clip(approach @ DOWN, -1.0, 1.0)))


def reach_reward(
    position_error: float, angle_error: float, orientation_weight: float = ORIENTATION_WEIGHT
) -> float:
    return -(position_error + orientation_weight * angle_error)


def is_success(
    position_error: float,
    angle_error: float,
    position_tol: float = SUCCESS_POSITION_M,
    angle_tol_deg: float = SUCCESS_ANGLE_DEG,
) -> bool:
    return bool(position_error <= position_tol and angle_error <= math.radians(angle_tol_deg))
