"""When the hard QP is infeasible: the recovery QP (margins soft), then the brake.

The brake asks every joint to stop within BRAKE_PERIODS control periods: slowing the whole arm at
once lowers every pair's approach speed together, which no set of margins can conflict with. A
brake that only damps velocity lets the arm drift wherever the model's torques are wrong (a wrong
fault fit's gravity), so it also pulls each joint back toward where the brake began, with a bounded
stiffness (unlike integral action, which would push through a contact). It is
itself a QP under the torque limits and the joint position / velocity bounds; if even that fails, the
torques that stop the joints are clipped to the limits.
"""

from __future__ import annotations

import numpy as np

from bpm_control.controllers.solver import QPSolver
from bpm_control.models.linalg import solve

BRAKE_PERIODS = 5.0  # the brake asks to stop within this many control periods (torque permitting)


def recovery_solve(
    solver: QPSolver,
    P: np.ndarray,
    c: np.ndarray,
    G_hard: np.ndarray,
    h_hard: np.ndarray,
    G_soft: np.ndarray,
    h_soft: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    tracking_weight: float,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Least margin violation first, tracking second: (q̈, slack per soft row) or None."""
    nv, k = len(c), len(h_soft)
    P_r = np.zeros((nv + k, nv + k))
    P_r[:nv, :nv] = P * tracking_weight
    P_r[nv:, nv:] = np.eye(k)
    c_r = np.concatenate([c * tracking_weight, np.zeros(k)])
    G = np.block([[G_hard, np.zeros((len(G_hard), k))], [G_soft, -np.eye(k)]])
    z = solver.solve(
        P_r, c_r, G, np.concatenate([h_hard, h_soft]), np.r_[lb, np.zeros(k)], np.r_[ub, np.full(k, np.inf)]
    )
    return None if z is None else (z[:nv], z[nv:])


def brake_solve(
    solver: QPSolver,
    G_tau: np.ndarray,
    h_tau: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    dq: np.ndarray,
    locked: np.ndarray,
    dt: float,
    hold: np.ndarray | None = None,
) -> np.ndarray | None:
    """The acceleration closest to a stop in BRAKE_PERIODS periods within torque and joint bounds,
    pulled back toward where the brake began by `hold` (a stiffness × the displacement since)."""
    target = brake_target(dq, locked, dt, hold)
    return solver.solve(np.eye(len(dq)), -target, G_tau, h_tau, lb, ub)


def brake_target(dq: np.ndarray, locked: np.ndarray, dt: float, hold: np.ndarray | None) -> np.ndarray:
    """The brake's acceleration: velocity damped out over BRAKE_PERIODS periods, less `hold`."""
    target = -dq / (BRAKE_PERIODS * dt)
    if hold is not None:
        target = target - hold
    target[locked] = 0.0
    return target


def brake_acceleration(
    M: np.ndarray,
    h: np.ndarray,
    dq: np.ndarray,
    locked: np.ndarray,
    tau_max: np.ndarray,
    dt: float,
    hold: np.ndarray | None = None,
) -> np.ndarray:
    """Decelerate to rest over a few periods within the torque limits: the acceleration the clipped
    torques actually give the free joints of the locked chain."""
    x = brake_target(dq, locked, dt, hold)
    tau = np.clip(M @ x + h, -tau_max, tau_max)
    free = ~locked
    xf = np.zeros_like(x)
    if free.any():
        xf[free] = solve(M[np.ix_(free, free)], (tau - h)[free])
    return xf
