"""Reach, close the gripper on the object and lift it, in DART (the demo's last act)."""
from __future__ import annotations

from typing import Callable

import numpy as np

from bpm_control.learning.reach_env import ReachEnv
from bpm_control.sim import FaultSet


def grasp_and_lift(policy: Callable[[np.ndarray], np.ndarray], faults: FaultSet, seed: int = 0,
                   lift: float = 0.08) -> dict:
    """The policy reaches the object with the jaws held open; then close, lift by `lift` m, hold."""
    env = ReachEnv(faults=faults, with_object=True, terminate_on_success=True)
    obs, info = env.reset(seed=seed)
    start = env.plant.object_position
    done = False
    while not done:  # reach, jaws open
        action = np.asarray(policy(obs), float).copy()
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    reached = bool(info["is_success"])
    arm = env.arm
    movable = np.ones(8, bool)
    movable[7] = False
    for f in env.faults.of_mode("frozen"):
        movable[f.index] = False
    for _ in range(6):  # centre the open jaws on the object the camera sees (x, y only)
        q = obs[:8].astype(float).copy()
        error = np.r_[env.plant.object_position[:2] - obs[8:10], 0.0]
        J = arm.frame_jacobian(q)[:3][:, movable]
        q[movable] += J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), error)
        q[7] = arm.upper[7]
        obs, *_ = env.track(np.clip(q, arm.lower, arm.upper))
    q = obs[:8].astype(float).copy()
    env.controller.gripper_servo = True  # grasping: the gripper servo squeezes with its force limit
    for _ in range(10):  # close the jaws, the arm held where it is
        q[7] = 0.0
        obs, *_ = env.track(q)
    for _ in range(8):  # lift: damped least-squares steps of the hand straight up
        q = obs[:8].astype(float).copy()
        J = arm.frame_jacobian(q)[:3][:, movable]
        dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), np.array([0.0, 0.0, lift / 8]))
        q[movable] += dq
        q[7] = 0.0
        obs, *_ = env.track(np.clip(q, arm.lower, arm.upper))
    for _ in range(10):
        obs, *_ = env.track(q)
    end = env.plant.object_position
    rise = float(end[2] - start[2])
    return {"reached": reached, "object_rise_m": rise, "lifted": bool(rise > 0.5 * lift),
            "reach_error_m": info["position_error_m"]}
