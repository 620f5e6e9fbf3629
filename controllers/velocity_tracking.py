"""How the joints followed the planned velocities, and what the next plan must allow for.

Each period the QP plans a next velocity v⁺ = q̇ + q̈·dt; the plant then shows q̇'. Two errors of the
planning model show up there, whatever their cause (a wrong fit's inertia, a load, a collision):

- A **gain**: the joint changes its speed g times what was planned, q̇' − q̇ ≈ g·(v⁺ − q̇). With
  g > 2 every one-step (deadbeat) correction overshoots further than the error it corrects — the PD
  reference's damping alone (Kd·dt·g > 2) and the bounds on v⁺ both chatter, growing until the
  torque limits cap them, well past the joint's speed. The measured gain divides the planned change
  so that what the joint does is what was planned.
- A **residual** |q̇' − v⁺| left after that: the velocity cap keeps that much below the joint's own
  limit, so the plan's end point plus the error it showed over the last periods stays within it.

And a promise about the physical joint: a joint measured above its own speed limit is braked (its
cap lowered) for the next periods, whatever the plan said.
"""

from __future__ import annotations

import numpy as np


class VelocityTracking:
    """Per joint: the measured acceleration gain (1 where the model is right), the recent
    velocity-tracking error and the overspeed hold.

    `observe(dq)` at the start of a step compares the velocity the joint now has with the one the
    last step planned; `planned(dq, v_next)` records this step's plan. `gain_floor`: gains below it
    count as 1 (the deadbeat bounds overshoot by (g − 1)·their step, small there, and a plan that is
    right keeps its numbers); `min_change`: per joint, planned changes smaller than this carry no
    gain evidence (rad/s); `smoothing`: the weight of each new gain sample; `window`: periods the
    residual error is remembered; `hold`: periods an overspeed keeps its joint braked; `margin`:
    whether the cap keeps the residual below the limit (a position servo's own lag is no model
    error: its plant gets the overspeed brake only, with `gain_floor` = inf)."""

    def __init__(
        self,
        speed_limit: np.ndarray,
        min_change: np.ndarray,
        gain_floor: float = 1.5,
        max_gain: float = 10.0,
        smoothing: float = 0.3,
        window: int = 20,
        hold: int = 20,
        brake_scale: float = 0.5,
        margin: bool = True,
    ) -> None:
        self.speed_limit = speed_limit
        self.min_change = min_change
        self.gain_floor, self.max_gain, self.smoothing = gain_floor, max_gain, smoothing
        self.window, self.hold, self.brake_scale, self.margin = window, hold, brake_scale, margin
        self.reset()

    def reset(self) -> None:
        n = len(self.speed_limit)
        self._gain = np.ones(n)
        self._used_gain = np.ones(n)  # what `gain` returns: the gain with those below the floor at 1
        self._errors = np.zeros((self.window, n))  # ring buffer of |q̇' − v⁺|
        self._slot = 0
        self._held = np.zeros(n, dtype=int)  # periods of overspeed brake left per joint
        self._holding = False
        self._last_dq: np.ndarray | None = None
        self._last_plan: np.ndarray | None = None

    def observe(self, dq: np.ndarray) -> None:
        """Take this period's measured velocities as the outcome of the last plan."""
        if self._holding:
            self._held -= 1
            np.maximum(self._held, 0, out=self._held)
        over = np.abs(dq) > self.speed_limit
        if over.any():
            self._held[over] = self.hold
        self._holding = bool(self._held.any())
        if self._last_plan is None or self._last_dq is None:
            return
        planned = self._last_plan - self._last_dq
        error = self._errors[self._slot]
        np.subtract(dq, self._last_plan, out=error)
        np.abs(error, out=error)
        self._slot = (self._slot + 1) % self.window
        evidence = np.abs(planned) >= self.min_change
        if evidence.any():
            # shown / planned change where there is evidence; elsewhere the gain stays as it is
            ratio = (dq - self._last_dq) / np.where(evidence, planned, 1.0)
            np.minimum(np.maximum(ratio, 0.0, out=ratio), self.max_gain, out=ratio)
            self._gain += self.smoothing * (ratio - self._gain) * evidence
            self._used_gain = np.where(self._gain >= self.gain_floor, self._gain, 1.0)

    def planned(self, dq: np.ndarray, v_next: np.ndarray) -> None:
        """Record this period's measured velocity and the next velocity the step planned."""
        self._last_dq, self._last_plan = dq, v_next

    @property
    def gain(self) -> np.ndarray:
        """Per joint, ≥ 1: what a planned change of speed is divided by."""
        return self._used_gain

    def cap(self, velocity_cap: np.ndarray) -> np.ndarray:
        """The planning cap kept the recent tracking error below each joint's own limit (never
        below a quarter of the cap), and lowered on joints braked for an overspeed."""
        capped = velocity_cap
        if self.margin:
            room = self.speed_limit - self._errors.max(axis=0)
            capped = np.minimum(velocity_cap, np.maximum(room, 0.25 * velocity_cap))
        if self._holding:
            capped = np.where(self._held > 0, self.brake_scale * capped, capped)
        return capped
