"""What one controller step decided and why."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bpm_control.sim.types import Command


@dataclass
class ControlResult:
    """One inner step: the command, whether it is the brake fallback, and the active constraints.

    active_* are per joint (position limit / velocity limit / torque limit at its bound);
    active_pairs are indices into `arm.collision_pairs` whose margin row is tight.
    """

    command: Command
    qdd: np.ndarray
    fallback: bool
    status: str
    active_position: np.ndarray
    active_velocity: np.ndarray
    active_torque: np.ndarray
    active_pairs: np.ndarray
    frozen: np.ndarray
    min_distance: float
    max_slack: float
    residual: float
    hidden_fault: bool
    timings: dict[str, float]  # seconds: dynamics (CRBA, RNEA), distances (coal + rows), build, solve

    @property
    def solve_time_s(self) -> float:
        return self.timings["solve"]

    @property
    def active_constraints(self) -> list[str]:
        """Human-readable names of the tight constraints."""
        names = [f"position_limit:{i + 1}" for i in np.flatnonzero(self.active_position)]
        names += [f"velocity_limit:{i + 1}" for i in np.flatnonzero(self.active_velocity)]
        names += [f"torque_limit:{i + 1}" for i in np.flatnonzero(self.active_torque)]
        names += [f"margin:{k}" for k in self.active_pairs]
        return names
