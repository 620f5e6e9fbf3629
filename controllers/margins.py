"""Self-collision and arm–table margins as velocity dampers on the next-step velocity.

For each pair closer than the detection distance d_i, with distance d and gradient row J_d
(ḋ = J_d·q̇, from coal witness points and normals), require

    J_d·(q̇ + q̈·dt) ≥ −(d − d_s) / τ_d

so that in discrete time d⁺ − d_s ≥ (d − d_s)(1 − dt/τ_d): the margin d_s is approached at most
exponentially and never crossed (to first order). Rows are returned as G·q̈ ≤ h.
"""
from __future__ import annotations

import numpy as np

from bpm_control.models.arm import DistanceRows


def damper_rows(
    rows: DistanceRows, dq: np.ndarray, margin: float, damper_time: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """(G, h) for G·q̈ ≤ h, one row per near pair."""
    J = rows.jacobian
    allowed_approach = (rows.distance - margin) / damper_time  # may be negative: then move apart
    G = -J * dt
    h = J @ dq + allowed_approach
    return G, h
