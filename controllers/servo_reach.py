"""What a position servo can deliver in one control period: rows that keep the plan within it.

A Dynamixel servo moves its own reference r toward its goal at no more than its moving speed s, and
drives its link by its loop's error from r. The leading set-point asks for the planned torque τ at
the planned speed v⁺ by a goal (τ + b·v⁺)/k ahead of the integrated reference S + v⁺·dt (k the loop's
stiffness, b its back-EMF damping); a goal that r cannot reach within the period is a torque the
servo does not deliver yet, so the arm moves in a combination the QP never planned. The rows keep
that goal within r ± s·dt:

    r − s·dt ≤ S + v⁺·dt + (M q̈ + h + b·v⁺)/k ≤ r + s·dt,      v⁺ = q̇ + q̈·dt,

i.e. each servo's torque changes by at most k·s·dt a period. r is the controller's emulation of the
servo's reference (the same ramp the servo runs, from the goals and moving speeds it was sent).
The rows are elastic: a goal out of reach is sometimes forced on the plan (an imprecise joint's
encoder jumps with its draw, the arm sags at torque-on, a joint must brake for its stop). The step
then keeps every other row and asks for the goals least out of reach (status "stretched"); only
if that fails too do the margins soften (the recovery QP), without these rows.
"""

from __future__ import annotations

import numpy as np

from bpm_control.controllers.step import Inequalities, StepState
from bpm_control.models.servo_models import ServoBank


class ServoReach:
    """Each servo's goal within its reference's reach this period (rows in radians of goal)."""

    name = "servo_reach"
    soft = False
    elastic = True

    def __init__(self, servos: ServoBank) -> None:
        self.servos = servos  # the servos' loop constants and their references' ramp speeds

    def compute(self, step: StepState) -> Inequalities:
        n, nv = len(self.servos.stiffness), len(step.dq)
        reference, start = step.servo_reference, step.setpoint_start
        if reference is None or start is None:
            return Inequalities(np.zeros((0, nv)), np.zeros(0))
        free = np.flatnonzero(~step.plan.locked[:n])
        k, b, dt = self.servos.stiffness[free], self.servos.damping[free], step.dt
        dq = step.dq[free]
        G = step.M[free] / k[:, None]
        G[np.arange(len(free)), free] += dt * dt + b * dt / k
        goal_at_rest = start[free] + dq * dt + (step.h[free] + b * dq) / k  # the goal at q̈ = 0
        reach = self.servos.ramp_speed(step.velocity_cap[:n])[free] * dt  # the speed the command sends
        upper = reference[free] + reach - goal_at_rest
        lower = reference[free] - reach - goal_at_rest
        return Inequalities(np.vstack([G, -G]), np.concatenate([upper, -lower]))
