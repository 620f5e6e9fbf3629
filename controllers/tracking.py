"""The tracking objective: min ½‖q̈ − q̈_ref‖² + ½·reg·‖q̈‖², q̈_ref = Kp (q* − q) − Kd q̇."""

from __future__ import annotations

import numpy as np


def reference_acceleration(
    q: np.ndarray, dq: np.ndarray, q_target: np.ndarray, kp: np.ndarray, kd: np.ndarray, locked: np.ndarray
) -> np.ndarray:
    """PD reference q̈_ref; zero for locked joints."""
    q_ref = kp * (q_target - q) - kd * dq
    q_ref[locked] = 0.0
    return q_ref


def tracking_objective(q_ref: np.ndarray, regularization: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, c) of ½ xᵀP x + cᵀx for the tracking term."""
    return np.eye(len(q_ref)) * (1.0 + regularization), -q_ref
