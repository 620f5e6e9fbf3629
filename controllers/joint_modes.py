"""Joints the model is unsure of: a probed joint (suspected frozen) may move only a little, an
unproven one (not yet seen to follow a command) accelerates gently, and while an imprecise joint is
believed every joint does. Each narrows the joint limits' bounds on q̈."""

from __future__ import annotations

import numpy as np

from bpm_control.controllers.planning import PROBE_SPEED
from bpm_control.controllers.step import Bounds, StepState
from bpm_control.models.linalg import clamp

PROBE_ACCELERATION = (
    10.0  # rad/s²: the most a probed joint accelerates (a frozen one then shakes the arm little)
)


class ProbedJoints:
    """A probed joint may move toward its target at PROBE_SPEED and PROBE_ACCELERATION at most."""

    name = "probed_joints"

    def compute(self, step: StepState, bounds: Bounds | None) -> Bounds:
        assert bounds is not None, "the joint limits come first"
        probing = step.plan.probing
        if not probing.any():
            return bounds
        lb, ub = bounds.lb.copy(), bounds.ub.copy()
        error = step.q_target - step.q_measured
        v = clamp(np.sign(error) * PROBE_SPEED, bounds.v_lo, bounds.v_up)
        lo, hi = (np.minimum(v, 0.0) - step.dq) / step.dt, (np.maximum(v, 0.0) - step.dq) / step.dt
        lb[probing] = clamp(-PROBE_ACCELERATION, lo, hi)[probing]
        ub[probing] = clamp(PROBE_ACCELERATION, lo, hi)[probing]
        return Bounds(lb, ub, bounds.v_lo, bounds.v_up)


class GentleJoints:
    """Unproven joints accelerate at most `unproven` rad/s²; while an imprecise joint is believed,
    every joint at most `imprecise` (within their bounds): its landing error makes M(q) wrong by an
    angle the QP cannot see, and the torque error grows with the acceleration asked (unbounded, the
    arm chatters at its speed limits and flings the jaw)."""

    name = "gentle_joints"

    def __init__(self, unproven: float, imprecise: float) -> None:
        self.unproven, self.imprecise = unproven, imprecise

    def compute(self, step: StepState, bounds: Bounds | None) -> Bounds:
        assert bounds is not None, "the joint limits come first"
        plan, lb, ub = step.plan, bounds.lb, bounds.ub
        if plan.imprecise:
            lb, ub = clamp(-self.imprecise, lb, ub), clamp(self.imprecise, lb, ub)
        if plan.unproven.any():
            a = self.unproven
            lo, hi = clamp(-a, lb, ub), clamp(a, lb, ub)
            lb, ub = np.where(plan.unproven, lo, lb), np.where(plan.unproven, hi, ub)
        return Bounds(lb, ub, bounds.v_lo, bounds.v_up)
