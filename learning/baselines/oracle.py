"""The fault-aware oracle: told the faults, it solves the reach IK with casadi/IPOPT and drives the
arm there through the same env and QP layer, whose fault belief is the truth (TrueFaultModel).
The upper bound for any learner.

IK in servo angles q_s (what the encoders read and the controller tracks); the links sit at
q_s + δ for offset joints, frozen joints are fixed at their true angle, and an imprecise joint's
error ε is unknown at solve time: the oracle aims at the nominal pose and, each step, corrects
with the pose it observes (closed loop), which is the best a bounded, redrawn disturbance allows.
"""
from __future__ import annotations

import numpy as np

from bpm_control.controllers.fault_belief import FAULTABLE, FaultBelief
from bpm_control.controllers.ik import FaultAwareIK
from bpm_control.learning.tasks.layout import OBS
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

    def update(self, measurement: Measurement, command: Command | None) -> FaultBelief:
        frozen = self.plant.frozen_mask[:FAULTABLE]
        bound = np.zeros(FAULTABLE)
        for f in self.plant.faults.of_mode("imprecise"):
            bound[f.index] = f.magnitude
        return FaultBelief(frozen_probability=frozen.astype(float), offset_rad=self.plant.hidden_offset[:FAULTABLE],
                           imprecision_rad=bound, locked=frozen.copy())


class Oracle:
    """A policy for ReachEnv that knows the faults: IK once per episode, then closed-loop steps."""

    def __init__(self, env, faults: FaultSet | None = None, correction_gain: float = 1.0) -> None:
        self.env = env.unwrapped
        self.env.controller.estimator = TrueFaultModel(self.env.plant)
        self.ik = FaultAwareIK(self.env.arm)
        self.faults = faults
        self.gain = correction_gain
        self._goal: np.ndarray | None = None
        self._q_goal: np.ndarray | None = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        env = self.env
        faults = env.faults if self.faults is None else self.faults
        q = OBS.joints(obs)
        target = OBS.target_position(obs)
        if self._goal is None or not np.allclose(self._goal, target):
            env.controller.declare_frozen([f.joint for f in faults.of_mode("frozen")])
            frozen_at = {f.joint: env.plant.link_positions[f.index] for f in faults.of_mode("frozen")}
            self._q_goal, _ = self.ik.solve(target, faults, q, frozen_at)
            self._goal = target.copy()
        q_goal = self._q_goal.copy()
        # closed loop on the observed hand: a Jacobian step for what the IK model still misses
        observed = OBS.hand_position(obs)
        delta = np.zeros(NQ)
        for f in faults.of_mode("offset"):
            delta[f.index] = f.magnitude
        model_hand = np.array(self.ik.fk(q + delta)[0]).reshape(-1)
        frozen = [f.joint for f in faults.of_mode("frozen")]
        q_goal += self.gain * self.env.arm.hand_step(q + delta, model_hand - observed, locked=frozen)
        return np.clip((q_goal - q) / env.action_scale, -1.0, 1.0)
