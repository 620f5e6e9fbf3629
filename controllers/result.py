"""What one controller step decided and why."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from bpm_control.models.plant import Command

if TYPE_CHECKING:
    from bpm_control.estimation.fault_belief import FaultBelief

ACTIVE_TOLERANCE = 1e-6  # a bound or row this close to tight counts as active
SLACK_TOLERANCE = 1e-9  # a recovery slack above this means its margin row was violated


@dataclass
class ControlResult:
    """One inner step: the command, whether it is the brake fallback, and the active constraints.

    status: "ok", "stretched" (every torque and margin row held, the elastic rows missed least: a
    position servo's goal beyond what its own reference reaches this period, the margins at a
    far-uncertain joint's interval ends), "recovery" (margins softened), "brake" (no QP
    solution), "solver_error" (the backend raised: the brake too, with the exception's text in
    `solver_error`) or "bad_measurement".

    active_* are per joint (position limit / velocity limit / torque limit at its bound);
    active_pairs are indices into `arm.collision_pairs` whose margin row is tight.
    """

    command: Command
    qdd: np.ndarray
    fallback: bool
    status: str
    active: ActiveSets | Callable[[], ActiveSets]  # worked out on first read: the env reads few steps'
    frozen: np.ndarray
    min_distance: float
    max_slack: float
    residual: float
    hidden_fault: bool
    timings: dict[
        str, float
    ]  # seconds: estimator, dynamics (CRBA, RNEA), distances (coal + rows), build, solve
    belief: FaultBelief | None = None  # what the step planned with (None: blind)
    solver_error: str | None = None  # the backend's exception in this step, if it raised

    @property
    def active_sets(self) -> ActiveSets:
        """Which bounds and rows are tight (worked out from the step's QP the first time it is read)."""
        if callable(self.active):
            self.active = self.active()
        return self.active

    @property
    def active_position(self) -> np.ndarray:
        return self.active_sets.position

    @property
    def active_velocity(self) -> np.ndarray:
        return self.active_sets.velocity

    @property
    def active_torque(self) -> np.ndarray:
        return self.active_sets.torque

    @property
    def active_pairs(self) -> np.ndarray:
        return self.active_sets.pairs

    @property
    def active_constraints(self) -> list[str]:
        """Human-readable names of the tight constraints."""
        names = [f"position_limit:{i + 1}" for i in np.flatnonzero(self.active_position)]
        names += [f"velocity_limit:{i + 1}" for i in np.flatnonzero(self.active_velocity)]
        names += [f"torque_limit:{i + 1}" for i in np.flatnonzero(self.active_torque)]
        names += [f"margin:{k}" for k in self.active_pairs]
        return names


@dataclass
class ActiveSets:
    """Which bounds and rows of a solved QP are tight."""

    position: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    pairs: np.ndarray


def active_sets(
    x: np.ndarray,
    fallback: bool,
    lb: np.ndarray,
    ub: np.ndarray,
    v_lo: np.ndarray,
    v_up: np.ndarray,
    velocity_cap: np.ndarray,
    tau: np.ndarray,
    tau_max: np.ndarray,
    locked: np.ndarray,
    pair_of_row: np.ndarray | None,
    G_d: np.ndarray,
    h_d: np.ndarray,
    slack: np.ndarray,
) -> ActiveSets:
    """The tight constraints at the acceleration x (after a brake fallback no margin row is active)."""
    tol = ACTIVE_TOLERANCE
    free = ~locked
    pairs = np.zeros(0, dtype=int)
    if len(h_d) and not fallback:
        tight = (h_d - G_d @ x < tol * (1 + np.abs(h_d))) | (slack > SLACK_TOLERANCE)
        if pair_of_row is not None:  # a pair may have several rows (damper horizons, sampled models)
            pairs = np.unique(pair_of_row[tight])
    torque = np.zeros_like(locked)
    torque[free] = np.abs(tau[free]) >= tau_max[free] - tol
    at_lo, at_hi = (x <= lb + tol) & free, (x >= ub - tol) & free
    by_velocity = (at_lo & (v_lo <= -velocity_cap + tol)) | (at_hi & (v_up >= velocity_cap - tol))
    return ActiveSets((at_lo | at_hi) & ~by_velocity, by_velocity, torque, pairs)
