"""One inner step's QP in parts: what every constraint family reads (StepState), what each returns
(Bounds on q̈, or Inequalities G·q̈ ≤ h), the interface they share, and the assembled StepProblem."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from bpm_control.controllers.disturbance import DisturbanceObserver
from bpm_control.controllers.planning import PlanningModel
from bpm_control.models.arm import DistanceRows


@dataclass(frozen=True)
class StepState:
    """What the families see this step: the encoders (q_measured, dq), the target, the planning
    model, the dynamics at the model's angles, the near pairs, the margin (m), the velocity cap and
    the acceleration gain each joint showed (its planned changes of speed are divided by it); on a
    position-servo plant, each servo's emulated reference and the set-point's start."""

    q_measured: np.ndarray
    dq: np.ndarray
    q_target: np.ndarray
    plan: PlanningModel
    M: np.ndarray
    h: np.ndarray
    rows: DistanceRows
    margin: float
    velocity_cap: np.ndarray
    dt: float
    acceleration_gain: np.ndarray | float = 1.0
    servo_reference: np.ndarray | None = None  # position servos: where each one's own reference is
    setpoint_start: np.ndarray | None = None  # and the integrated set-point the next one starts from
    # the near pairs with a far-uncertain joint at either end of its interval, and the uncertainty
    # each such model leaves (see PlanningModel.sampled_models)
    sampled_rows: tuple[tuple[DistanceRows, np.ndarray], ...] = ()


@dataclass(frozen=True)
class Bounds:
    """lb ≤ q̈ ≤ ub, with the next-velocity bounds (v_lo, v_up) the joint limits gave."""

    lb: np.ndarray
    ub: np.ndarray
    v_lo: np.ndarray
    v_up: np.ndarray


@dataclass(frozen=True)
class Inequalities:
    """G·q̈ ≤ h; `pair_index` (the margins') is, per row, the near pair it guards."""

    G: np.ndarray
    h: np.ndarray
    pair_index: np.ndarray | None = None


class BoundFamily(Protocol):
    """A family that sets or narrows the bounds on q̈ (applied in order, each on the last's)."""

    name: str

    def compute(self, step: StepState, bounds: Bounds | None) -> Bounds: ...


class RowFamily(Protocol):
    """A family of inequality rows; `soft` rows are the ones a recovery QP may violate; `elastic`
    rows are kept as closely as can be when they cannot all hold with the rest (neither hard nor
    soft)."""

    name: str
    soft: bool
    elastic: bool

    def compute(self, step: StepState) -> Inequalities: ...


@dataclass
class StepProblem:
    """One step's QP: the state it was built from, the tracking objective ½xᵀPx + costᵀx, the bounds,
    each row family's rows by name (in the families' order), and which families are soft or
    elastic."""

    state: StepState
    observer: DisturbanceObserver | None
    P: np.ndarray
    cost: np.ndarray
    bounds: Bounds
    inequalities: dict[str, Inequalities] = field(default_factory=dict)
    soft: frozenset[str] = frozenset()
    elastic: frozenset[str] = frozenset()

    def stacked(self, soft: bool | None = None, elastic: bool | None = None) -> Inequalities:
        """The rows of every family (soft=None, elastic=None), of the hard (soft=False) or soft
        (soft=True) ones, or of the elastic ones (elastic=True) or all but those (elastic=False)."""
        if elastic is not None:
            blocks = [rows for name, rows in self.inequalities.items() if (name in self.elastic) == elastic]
        else:
            blocks = [
                rows
                for name, rows in self.inequalities.items()
                if soft is None or (name not in self.elastic and (name in self.soft) == soft)
            ]
        if not blocks:
            nv = len(self.cost)
            return Inequalities(np.zeros((0, nv)), np.zeros(0))
        if len(blocks) == 1:
            return blocks[0]
        return Inequalities(np.vstack([b.G for b in blocks]), np.concatenate([b.h for b in blocks]))
