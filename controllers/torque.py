"""Actuator torque limits through the dynamics: −τ_max ≤ M(q) q̈ + h(q, q̇) ≤ τ_max."""

from __future__ import annotations

import numpy as np


def torque_rows(
    M: np.ndarray, h: np.ndarray, tau_max: np.ndarray, free: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(G, h) for G·q̈ ≤ h; a locked joint's rows are dropped (its torque is the lock's business)."""
    Mf, hf, tmax = M[free], h[free], tau_max[free]
    return np.vstack([Mf, -Mf]), np.concatenate([tmax - hf, tmax + hf])
