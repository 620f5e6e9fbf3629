"""The fault timeline both plants share: onsets, the active faults and the hidden link − servo angles.

A plant owns one FaultSchedule and calls `advance(now, positions, goals)` with its own clock and the
servo goals it was commanded; the schedule says which faults became active (the plant then applies
their physics: DART locks a joint, the bus driver holds the servo) and keeps the hidden angle of every
offset or imprecise joint.
"""

from __future__ import annotations

import math

import numpy as np

from bpm_control.models.faults import Fault, FaultSet, check_frozen_angle

TIME_TOLERANCE = 1e-9  # s: an onset this close counts as reached
DEFAULT_DEADBAND = math.radians(0.5)  # a servo goal move smaller than this is no new goal


class FaultSchedule:
    """Pending and active faults of one plant, with the imprecise joints' redraws.

    An imprecise joint's error ε ~ U(−m, m) is drawn when it fails and again whenever its servo goal
    moves by more than `deadband` from the goal it last landed on: a joint held still stays where it
    landed. `rng` is the plant's random stream.
    """

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        rng: np.random.Generator,
        deadband: float = DEFAULT_DEADBAND,
    ) -> None:
        if not (math.isfinite(deadband) and deadband >= 0):
            raise ValueError(f"deadband must be a finite angle ≥ 0 rad, got {deadband!r}")
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.rng = rng
        self.deadband = float(deadband)
        self.clear()

    def clear(self) -> None:
        """The healthy arm: nothing pending, nothing active."""
        n = len(self.lower)
        self.faults = FaultSet()
        self.pending: list[tuple[float, Fault]] = []
        self.active: list[Fault] = []
        self.frozen = np.zeros(n, dtype=bool)
        self.frozen_at = np.zeros(n)
        self.hidden = np.zeros(n)  # link angle minus servo angle per joint
        self._landed_goal = np.full(n, np.nan)  # imprecise joints: the goal of the last draw

    @property
    def busy(self) -> bool:
        """Whether `advance` has anything to do."""
        return bool(self.pending or self.active)

    def check(self, faults: FaultSet) -> FaultSet:
        """The merged fault set if `faults` can be added (distinct joints, frozen angles in limits)."""
        if not isinstance(faults, FaultSet):
            raise ValueError(f"inject() takes a FaultSet, got {type(faults).__name__}")
        merged = FaultSet([*self.faults, *faults])  # refuses a joint that is already faulty
        for f in faults.of_mode("frozen"):  # this plant's arm, which may not be the shipped one
            check_frozen_angle(f, self.lower[f.index], self.upper[f.index])
        return merged

    def inject(self, faults: FaultSet, now: float) -> None:
        """Schedule `faults`, each `onset` seconds after `now`."""
        self.faults = self.check(faults)
        self.pending.extend((now + f.onset, f) for f in faults)

    def advance(self, now: float, positions: np.ndarray, goals: np.ndarray) -> list[Fault]:
        """Activate the faults due by `now` (a frozen joint sticks at `positions` unless told an
        angle) and redraw the error of an imprecise joint whose goal moved past the deadband (or
        that just failed); returns the newly active faults."""
        due = [item for item in self.pending if item[0] <= now + TIME_TOLERANCE]
        for item in due:
            self.pending.remove(item)
            self._activate(item[1], positions)
        for f in self.active:
            if f.mode != "imprecise":
                continue
            i = f.index
            if not abs(goals[i] - self._landed_goal[i]) <= self.deadband:  # NaN: just failed
                self._landed_goal[i] = goals[i]
                self.hidden[i] = self.rng.uniform(-f.magnitude, f.magnitude)
        return [f for _, f in due]

    def _activate(self, fault: Fault, positions: np.ndarray) -> None:
        i = fault.index
        if fault.mode == "frozen":
            self.frozen[i] = True
            self.frozen_at[i] = positions[i] if fault.magnitude is None else fault.magnitude
        elif fault.mode == "offset":
            self.hidden[i] = fault.magnitude
        self.active.append(fault)
