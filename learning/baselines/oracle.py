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
from bpm_control.learning.tasks.success import SUCCESS_ANGLE_DEG, SUCCESS_POSITION_M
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


IK_RANDOM_STARTS = 24  # seeded starts tried after the current posture and HOME
IK_START_SEED = 0
CLEARANCE_SLACK_M = 0.003  # a goal pose this far beyond the QP's margin, so the dampers let the arm settle there
CLEARING_STEPS, CLEARING_GAIN = 40, 2.0
DOWN = np.array([0.0, 0.0, -1.0])


class Oracle:
    """A policy for ReachEnv that knows the faults: IK once per episode, then closed-loop steps.

    The goal pose is the closest (in joint space) of the IK solutions that put the hand on the target
    with the approach axis within the success tilt and every link clear of the QP's margin: a pose
    inside the margin is one the safety layer never lets the arm reach."""

    def __init__(self, env, faults: FaultSet | None = None, correction_gain: float = 1.0) -> None:
        self.env = env.unwrapped
        self.env.controller.estimator = TrueFaultModel(self.env.plant)
        self.ik = FaultAwareIK(self.env.arm)
        self.tilt_ik = FaultAwareIK(self.env.arm, max_tilt_deg=SUCCESS_ANGLE_DEG)
        self.clearance = self.env.controller.config.margin + CLEARANCE_SLACK_M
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
            self._q_goal = self._goal_pose(target, faults, q, frozen_at)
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

    def _goal_pose(self, target: np.ndarray, faults: FaultSet, q: np.ndarray, frozen_at: dict) -> np.ndarray:
        """From the current posture and HOME first, then from seeded random starts; with both IKs
        (the tilt-bounded one fails to converge from some starts under several frozen joints)."""
        arm = self.env.arm
        delta = np.zeros(NQ)
        for f in faults.of_mode("offset"):
            delta[f.index] = f.magnitude
        locked = [f.joint for f in faults.of_mode("frozen")]
        rng = np.random.default_rng(IK_START_SEED)
        best, best_key = None, None
        for starts in ((), tuple(rng.uniform(arm.lower, arm.upper, (IK_RANDOM_STARTS, arm.nq)))):
            found = [c for ik in (self.ik, self.tilt_ik) for c, e in ik.candidates(target, faults, q, frozen_at, starts)
                     if np.isfinite(e)]
            for ik_pose in sorted(found, key=lambda c: float(np.linalg.norm(c - q))):
                # the IK pose, then the same slid clear (with few free joints the slide can cost the tilt)
                for c in (ik_pose, self._clear(ik_pose, delta, target, locked)):
                    key = self._score(c, delta, target)
                    if key[0] and key[1] >= self.clearance:
                        return c
                    if best_key is None or key > best_key:
                        best, best_key = c, key
        return best if best is not None else q.copy()

    def _score(self, q: np.ndarray, delta: np.ndarray, target: np.ndarray) -> tuple[bool, float, float]:
        """(hand on target within the success tilt, clearance capped at the wanted one, −error): on
        target first, then the clearest."""
        position, rotation = self.ik.fk(q + delta)
        err = float(np.linalg.norm(np.array(position).reshape(-1) - target))
        tilt_ok = -float(rotation[2, 2]) >= np.cos(np.radians(SUCCESS_ANGLE_DEG))
        gap = float(self.env.arm.collision_distances(q + delta).min())
        return tilt_ok and err <= SUCCESS_POSITION_M / 4, min(gap, self.clearance), -err

    def _clear(self, q: np.ndarray, delta: np.ndarray, target: np.ndarray, locked: list[int]) -> np.ndarray:
        """Slide an IK pose along the hand's null space (position and approach axis held) until every
        link clears the margin: the IK knows the joint limits, not the distances."""
        arm = self.env.arm
        lo, hi = np.maximum(arm.lower, arm.lower - delta), np.minimum(arm.upper, arm.upper - delta)
        for _ in range(CLEARING_STEPS):
            links = q + delta
            if arm.collision_distances(links).min() >= self.clearance:
                break
            hand = np.array(self.ik.fk(links)[0]).reshape(-1)
            push = arm.clearance_step(links, self.clearance + CLEARANCE_SLACK_M, gain=CLEARING_GAIN)
            q = np.clip(q + arm.hand_step(links, target - hand, locked, align=(2, DOWN), preferred=push), lo, hi)
        return q
