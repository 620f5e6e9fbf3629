"""The tracking objective: min ½‖q̈ − q̈_ref‖² + ½·reg·‖q̈‖², q̈_ref = Kp (q* − q) − Kd q̇."""

from __future__ import annotations

from functools import lru_cache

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
    return _hessian(len(q_ref), float(regularization)).copy(), -q_ref  # a copy: solvers may write to it


@lru_cache(maxsize=8)
def _hessian(n: int, regularization: float) -> np.ndarray:
    P = np.eye(n) * (1.0 + regularization)
    P.flags.writeable = False
    return P
