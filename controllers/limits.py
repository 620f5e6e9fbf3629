"""The joints' limits: position and velocity as bounds on the next-step velocity v⁺ = q̇ + q̈·dt,
and the actuators' torque through the dynamics, −τ_max ≤ M(q) q̈ + h(q, q̇) ≤ τ_max.

Discrete-time position bound: q + v⁺·dt ≤ q_max. Braking distance: v⁺ ≤ sqrt(2·a_brake·(q_max − q)),
so the joint can always stop before the limit with deceleration a_brake. A joint already past a limit
(an offset fault can put the measured angle there) gets "do not go further out": v⁺ ≤ 0 at the upper
side, v⁺ ≥ 0 at the lower, which keeps the problem feasible and lets it move back in.
"""

from __future__ import annotations

import numpy as np

from bpm_control.controllers.step import Bounds, Inequalities, StepState


def next_velocity_bounds(
    q: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity_limit: np.ndarray,
    a_brake: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(v_lo, v_up) with v_lo ≤ 0 ≤ v_up for the next-step joint velocity."""
    room_up = np.maximum(upper - q, 0.0)
    room_lo = np.maximum(q - lower, 0.0)
    v_up = np.minimum(np.minimum(velocity_limit, np.sqrt(2.0 * a_brake * room_up)), room_up / dt)
    v_lo = -np.minimum(np.minimum(velocity_limit, np.sqrt(2.0 * a_brake * room_lo)), room_lo / dt)
    return v_lo, v_up


def acceleration_bounds(
    q: np.ndarray,
    dq: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    velocity_limit: np.ndarray,
    a_brake: np.ndarray,
    dt: float,
    locked: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lb, ub) on q̈ from the next-velocity bounds (locked joints: q̈ = 0), and (v_lo, v_up)."""
    v_lo, v_up = next_velocity_bounds(q, lower, upper, velocity_limit, a_brake, dt)
    lb, ub = (v_lo - dq) / dt, (v_up - dq) / dt
    lb[locked] = 0.0
    ub[locked] = 0.0
    return lb, ub, v_lo, v_up


class JointLimits:
    """Position limits with braking and the velocity cap, at the model's angles narrowed by its
    uncertainty on both sides; locked joints held (q̈ = 0). The change of speed they allow is
    divided by the gain each joint showed, so that the joint, not only the plan, reaches v⁺."""

    name = "joint_limits"

    def __init__(self, lower: np.ndarray, upper: np.ndarray, a_brake: np.ndarray) -> None:
        self.lower, self.upper, self.a_brake = lower, upper, a_brake

    def compute(self, step: StepState, bounds: Bounds | None) -> Bounds:
        plan = step.plan
        u = plan.u if plan.stop_u is None else plan.stop_u
        lb, ub, v_lo, v_up = acceleration_bounds(
            plan.q,
            step.dq,
            self.lower + u,
            self.upper - u,
            step.velocity_cap,
            self.a_brake,
            step.dt,
            plan.locked,
        )
        gain = step.acceleration_gain
        return Bounds(lb / gain, ub / gain, v_lo, v_up)


class TorqueLimits:
    """Hard rows; a locked joint's rows are dropped (its torque is the lock's business), a probed
    one's kept."""

    name = "torque"
    soft = False
    elastic = False

    def __init__(self, tau_max: np.ndarray) -> None:
        self.tau_max = tau_max

    def compute(self, step: StepState) -> Inequalities:
        free = ~step.plan.locked | step.plan.probing
        Mf, hf, tmax = step.M[free], step.h[free], self.tau_max[free]
        return Inequalities(np.vstack([Mf, -Mf]), np.concatenate([tmax - hf, tmax + hf]))
