"""The fault-aware oracle: told the faults, it solves the reach IK with casadi/IPOPT and drives the
arm there through the same env and QP layer, whose fault belief is the truth (TrueFaultModel).
The upper bound for any learner.

IK in servo angles q_s (what the encoders read and the controller tracks); the links sit at
q_s + δ for offset joints, frozen joints are fixed at their true angle, and an imprecise joint's
error ε is unknown at solve time: the oracle aims at the nominal pose and, each step, corrects
with the pose it observes (closed loop), which is the best a bounded, redrawn disturbance allows.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bpm_control.estimation.fault_belief import FAULTABLE, FaultBelief
from bpm_control.learning.common.model_reach import FaultModel, ModelReach
from bpm_control.models import NQ, Command, FaultSet, Measurement
from bpm_control.sim import DartPlant


class TrueFaultModel:
    """The oracle's fault belief: the plant's own fault state as it happens (the oracle is told).

    It stands where the fault estimator stands under the QP, so the oracle's safety layer plans with
    the true offsets, the current imprecise draws and the frozen joints: an upper bound."""

    probe_duration = 0.0

    def __init__(self, plant: DartPlant) -> None:
        self.plant = plant

    def reset(self) -> None:
        pass

    def declare_frozen(self, joints: np.ndarray) -> None:
        pass

    def update(self, measurement: Measurement, command: Command | None, frame: Any = None) -> FaultBelief:
        """The plant's true faults as a sure belief (the camera's `frame` is not needed)."""
        frozen = self.plant.frozen_mask[:FAULTABLE]
        bound = np.zeros(FAULTABLE)
        for f in self.plant.faults.of_mode("imprecise"):
            bound[f.index] = f.magnitude
        return FaultBelief(
            frozen_probability=frozen.astype(float),
            offset_rad=self.plant.hidden_offset[:FAULTABLE],
            imprecision_rad=bound,
            locked=frozen.copy(),
        )


class Oracle(ModelReach):
    """A policy for ReachEnv that knows the faults: the model-based reach (`ModelReach`: IK to a goal
    pose clear of the QP's margin once per target, then closed-loop steps) with the true offsets and
    frozen angles, its QP planning with the true fault state (the env is made with
    `fault_model=TrueFaultModel`)."""

    def __init__(self, env, faults: FaultSet | None = None, correction_gain: float = 1.0) -> None:
        if not isinstance(env.unwrapped.fault_model, TrueFaultModel):
            raise ValueError(
                "the oracle plans with the true fault model: make its env with "
                "ReachEnv(..., fault_model=TrueFaultModel)"
            )
        super().__init__(env, self._told, correction_gain)
        self.faults = faults

    def _told(self, q: np.ndarray) -> FaultModel:
        env = self.env
        faults = env.faults if self.faults is None else self.faults
        frozen = [f.joint for f in faults.of_mode("frozen")]
        env.declare_frozen(frozen)
        return FaultModel(
            faults.offset_vector(NQ), {j: float(env.plant.link_positions[j - 1]) for j in frozen}
        )
