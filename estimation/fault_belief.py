"""What the controller believes about the arm's faults: the fault estimator's output, the QP's input."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from bpm_control.models.faults import MAX_IMPRECISION_DEG, Fault, FaultSet
from bpm_control.models.plant import NQ

MAX_IMPRECISION_RAD = math.radians(MAX_IMPRECISION_DEG)

FAULTABLE = NQ - 1  # joints 1..7; the gripper cannot fail
UNCERTAINTY_SIGMAS = 3.0  # an offset estimate's uncertainty, in standard deviations, for the margins
REPORT_OFFSET = math.radians(1.0)  # `faults()` names an offset only above this


def _zeros() -> np.ndarray:
    return np.zeros(FAULTABLE)


@dataclass(eq=False)
class FaultBelief:
    """Per joint 1..7 (index 0..6): the probability that it is frozen, the estimate of its hidden
    link − encoder angle with its standard deviation, and its imprecision bound (0: precise).

    `locked` is what the QP plans as frozen (the frozen probability with hysteresis), `probing` a
    locked joint the QP may move a little to test it, `stale` an imprecise joint that moved since the
    last camera frame (its current error is unknown within ±imprecision), `proven` a joint that has
    followed a command since the reset (until then the QP moves it gently). `unexplained_m` is the hand
    position residual the fit leaves at the last frame; `converged` says it is within the noise.
    """

    frozen_probability: np.ndarray = field(default_factory=_zeros)
    offset_rad: np.ndarray = field(default_factory=_zeros)
    offset_std_rad: np.ndarray = field(default_factory=_zeros)
    imprecision_rad: np.ndarray = field(default_factory=_zeros)
    locked: np.ndarray = field(default_factory=lambda: np.zeros(FAULTABLE, dtype=bool))
    probing: np.ndarray = field(default_factory=lambda: np.zeros(FAULTABLE, dtype=bool))
    stale: np.ndarray = field(default_factory=lambda: np.zeros(FAULTABLE, dtype=bool))
    proven: np.ndarray = field(default_factory=lambda: np.ones(FAULTABLE, dtype=bool))
    unexplained_m: float = 0.0
    converged: bool = True

    def __eq__(self, other: object) -> bool:
        """Field by field, arrays element-wise (two beliefs of the same evidence are equal)."""
        if not isinstance(other, FaultBelief):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))

    __hash__ = None  # type: ignore[assignment]  # mutable: unhashable, as a dataclass with eq is

    def _stale_interval(self) -> tuple[np.ndarray, np.ndarray]:
        """A stale joint's error lies within ±imprecision if it was redrawn, or at the fitted offset if
        it was not (a joint the fit's wandering estimates made look imprecise is an offset joint):
        the lowest and highest of the two, per joint (an estimate within the bound gives ±bound)."""
        bound, offset = self.imprecision_rad, self.offset_rad
        return np.minimum(-bound, offset), np.maximum(bound, offset)

    def model_offset(self) -> np.ndarray:
        """The angle to add to the encoders (8 entries, gripper 0) for the model the QP plans with."""
        out = np.zeros(NQ)
        out[:FAULTABLE] = self.offset_rad
        if self.stale.any():  # a redrawn error is centred on 0, or on the middle of the interval
            low, high = self._stale_interval()
            out[:FAULTABLE][self.stale] = (0.5 * (low + high))[self.stale]
        return out

    def uncertainty(self) -> np.ndarray:
        """How far (rad, 8 entries) the true link angle may be from the planning model's."""
        out = np.zeros(NQ)
        out[:FAULTABLE] = UNCERTAINTY_SIGMAS * self.offset_std_rad
        if self.stale.any():
            low, high = self._stale_interval()
            out[:FAULTABLE][self.stale] += (0.5 * (high - low))[self.stale]
        return out

    def faults(self) -> FaultSet:
        """The best-guess fault set (frozen angle and onset unknown: reported as plain `frozen`)."""
        out = []
        for i in range(FAULTABLE):
            if self.frozen_probability[i] > 0.5:
                out.append(Fault("frozen", i + 1))
            elif self.imprecision_rad[i] > 0:  # beyond the largest expressible bound: reported at it
                out.append(
                    Fault("imprecise", i + 1, min(float(self.imprecision_rad[i]), MAX_IMPRECISION_RAD))
                )
            elif abs(self.offset_rad[i]) > REPORT_OFFSET:
                out.append(Fault("offset", i + 1, float(self.offset_rad[i])))
        return FaultSet(out)

    def summary(self) -> dict:
        """JSON-friendly view (degrees), as the reach env puts it in `info`."""
        return {
            "frozen_probability": [round(float(p), 4) for p in self.frozen_probability],
            "offset_deg": [round(math.degrees(v), 3) for v in self.offset_rad],
            "offset_std_deg": [round(math.degrees(v), 3) for v in self.offset_std_rad],
            "imprecision_deg": [round(math.degrees(v), 3) for v in self.imprecision_rad],
            "unexplained_m": float(self.unexplained_m),
            "converged": bool(self.converged),
            "faults": str(self.faults()),
        }
