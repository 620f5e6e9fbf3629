"""The response to a model / observation mismatch: wider margins and lower speed, ramped and held."""

from __future__ import annotations

import numpy as np

from bpm_control.controllers.config import QPConfig


class HiddenFaultResponse:
    """Margin and speed scale while the mismatch monitor sees a hidden fault.

    The response ramps in and out over `hidden_fault_ramp` s (a step change would ask the arm for a
    violent move) and the widening follows the residual's peak, which decays over `hidden_fault_hold` s.
    """

    def __init__(self, config: QPConfig, dt: float) -> None:
        self.config, self.dt = config, dt
        self.reset()

    def reset(self) -> None:
        self.level, self.residual_peak = 0.0, 0.0

    def update(self, hidden: bool, residual: float) -> tuple[float, float]:
        """(margin, speed scale) for this step."""
        c = self.config
        step = self.dt / c.hidden_fault_ramp
        self.level = min(1.0, self.level + step) if hidden else max(0.0, self.level - step)
        self.residual_peak = max(residual, self.residual_peak * np.exp(-self.dt / c.hidden_fault_hold))
        widen = self.level * min(self.residual_peak, c.hidden_fault_margin)
        slow = 1.0 - self.level * (1.0 - c.hidden_fault_speed_scale)
        return c.margin + widen, c.speed_scale * slow
