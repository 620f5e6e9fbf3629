"""A reach behaviour from a fault model instead of a network: fault-aware IK to a goal pose once per
target, then each period the servo angles toward it plus a Jacobian step for what the model still
misses on the observed hand (closed loop on the camera).

The fault model says which joints are frozen (and where) and how far each link sits from its encoder
(the offsets); the oracle is told the injected faults, BPM's model candidate asks the safety layer's
fault estimator (`FaultBelief`: from encoders and the camera, never the injected faults).

The goal pose puts the hand on the target within the success tilt with every link
`CLEARANCE_SLACK_M` beyond the QP's margin; a pose inside the margin is first slid along the hand's
null space out of it. A goal inside the margin is one the safety layer never lets the arm reach (the
arm stops short of the target). It is searched first by damped least squares on Pinocchio from the
current posture and from HOME (their null space drawn toward HOME), then from seeded random starts
(each drawn toward itself, so that each keeps its own elbow branch), and only when all of those fail
by IPOPT: the nearest (in joint space) of the orientation-weighted and tilt-bounded IK solutions from
the current posture and HOME, then from seeded random starts.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from bpm_control.controllers.ik import FaultAwareIK
from bpm_control.learning.tasks.layout import OBS
from bpm_control.learning.tasks.success import SUCCESS_ANGLE_DEG, SUCCESS_POSITION_M
from bpm_control.models import HOME, NQ, Fault, FaultSet

IK_RANDOM_STARTS = 24  # seeded starts tried after the current posture and HOME
DLS_RANDOM_STARTS = 8  # of those, the first ones least squares tries before IPOPT is asked
IK_START_SEED = 0
CLEARANCE_SLACK_M = (
    0.003  # a goal pose this far beyond the QP's margin, so the dampers let the arm settle there
)
CLEARING_STEPS, CLEARING_GAIN = 40, 2.0
DLS_ITERATIONS = 60  # damped least-squares steps from a start before IPOPT is asked
DLS_STEP_M = 0.05  # the most one step asks the hand to move (the linearisation holds that far)
POSTURE_GAIN = 0.1  # the pull toward the anchor posture in the hand's null space, per step
CLEARANCE_DAMPING = 1e-4  # m²: the Gauss-Newton clearance step's damping where near pairs conflict
DOWN = np.array([0.0, 0.0, -1.0])


@dataclass
class FaultModel:
    """What a model-based reach plans with: offsets (rad, per joint, links at servo + offset) and
    frozen joints (numbered 1..7) with the angles they are held at."""

    offsets: np.ndarray = field(default_factory=lambda: np.zeros(NQ))
    frozen_at: dict[int, float] = field(default_factory=dict)

    def fault_set(self) -> FaultSet:
        faults = [Fault("frozen", j) for j in sorted(self.frozen_at)]
        faults += [
            Fault("offset", i + 1, float(d))
            for i, d in enumerate(self.offsets[: NQ - 1])
            if d != 0.0 and (i + 1) not in self.frozen_at
        ]
        return FaultSet(faults)


class ModelReach:
    """A policy for ReachEnv from a fault model: `fault_model(q)` is asked once per target."""

    def __init__(
        self,
        env,
        fault_model: Callable[[np.ndarray], FaultModel],
        correction_gain: float = 1.0,
        replan_tolerance_rad: float | None = None,
    ) -> None:
        self.env = env.unwrapped
        self.fault_model = fault_model
        self.replan_tolerance = replan_tolerance_rad  # None: the model is asked once per target
        self.ik = FaultAwareIK(self.env.arm)
        self.tilt_ik = FaultAwareIK(self.env.arm, max_tilt_deg=SUCCESS_ANGLE_DEG)
        arm = self.env.arm  # the seeded starts, the same for every target
        self._random_starts = np.random.default_rng(IK_START_SEED).uniform(
            arm.lower, arm.upper, (IK_RANDOM_STARTS, arm.nq)
        )
        self.clearance = self.env.qp_config.margin + CLEARANCE_SLACK_M
        self.gain = correction_gain
        self._goal: np.ndarray | None = None
        self._q_goal: np.ndarray | None = None
        self._model = FaultModel()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        env = self.env
        q = OBS.joints(obs)
        target = OBS.target_position(obs)
        new_target = self._goal is None or not np.allclose(self._goal, target)
        model = self.fault_model(q) if new_target or self.replan_tolerance is not None else self._model
        if new_target or self._changed(model):
            self._model = model
            self._q_goal = self.goal_pose(target, model, q)
            self._goal = target.copy()
        q_goal = self._q_goal.copy()
        delta, locked = self._model.offsets, sorted(self._model.frozen_at)
        model_hand = np.array(self.ik.fk(q + delta)[0]).reshape(-1)
        q_goal += self.gain * env.arm.hand_step(q + delta, model_hand - OBS.hand_position(obs), locked=locked)
        return np.clip((q_goal - q) / env.action_scale, -1.0, 1.0)

    def _changed(self, model: FaultModel) -> bool:
        """A fault model that moved past the replanning tolerance (a joint found frozen or released,
        an offset estimate moved): the goal pose planned with the old one no longer holds."""
        if self.replan_tolerance is None:
            return False
        if set(model.frozen_at) != set(self._model.frozen_at):
            return True
        return float(np.max(np.abs(model.offsets - self._model.offsets))) > self.replan_tolerance

    def goal_pose(self, target: np.ndarray, model: FaultModel, q: np.ndarray) -> np.ndarray:
        """Servo angles to go to for `target` (see the module's docstring): the first candidate on
        target and clear; the best found when none is: on target first, then the clearest."""
        best, best_key = None, None
        for c in self._candidate_poses(target, model, q):
            key = self._score(c, model.offsets, target)
            if key[0] and key[1] >= self.clearance:
                return c
            if best_key is None or key > best_key:
                best, best_key = c, key
        return best if best is not None else q.copy()

    def _candidate_poses(self, target: np.ndarray, model: FaultModel, q: np.ndarray) -> Iterator[np.ndarray]:
        """Goal-pose candidates in the order they are tried, each followed by the same slid clear (with
        few free joints the slide can cost the tilt): least squares from `q` and from HOME, then from
        the first seeded random starts, then IPOPT's solutions nearest `q` first, from `q` and HOME,
        then from all the seeded starts. A generator: the IPOPT solves run only if no earlier
        candidate is taken."""
        faults, random_starts = model.fault_set(), self._random_starts
        dls_starts = [(q, HOME), (HOME, HOME), *((s, s) for s in random_starts[:DLS_RANDOM_STARTS])]
        for start, anchor in dls_starts:
            near = self._least_squares_pose(target, model, start, anchor)
            yield near
            yield self._clear(near, model, target)
        for starts in ((), tuple(random_starts)):
            found = [
                c
                for ik in (self.ik, self.tilt_ik)
                for c, e in ik.candidates(target, faults, q, model.frozen_at, starts)
                if np.isfinite(e)
            ]
            for ik_pose in sorted(found, key=lambda c: float(np.linalg.norm(c - q))):
                yield ik_pose
                yield self._clear(ik_pose, model, target)

    def _least_squares_pose(
        self, target: np.ndarray, model: FaultModel, start: np.ndarray, anchor: np.ndarray
    ) -> np.ndarray:
        """Servo angles from `start` by damped least squares on the model's links: the hand onto the
        target with its approach axis turned down, and in what that leaves free, every link pushed
        beyond the margin (a Gauss-Newton step on the near pairs' distances) and, in what the pairs
        leave free, the posture drawn toward `anchor` (HOME keeps away from the joints' extremes,
        where links fold onto the base; a start as its own anchor keeps its elbow branch); frozen
        joints held where the model holds them; within the servo and link limits."""
        arm, delta, locked = self.env.arm, model.offsets, sorted(model.frozen_at)
        wanted = self.clearance + CLEARANCE_SLACK_M
        held = [j - 1 for j in locked]
        lo, hi = np.maximum(arm.lower, arm.lower - delta), np.minimum(arm.upper, arm.upper - delta)
        q = np.clip(start, lo, hi)
        for joint, angle in model.frozen_at.items():
            q[joint - 1] = angle
        for _ in range(DLS_ITERATIONS):
            links = q + delta
            error = target - arm.frame_placement(links).translation
            step = error * min(1.0, DLS_STEP_M / max(float(np.linalg.norm(error)), 1e-12))
            prefer = POSTURE_GAIN * (anchor - q)
            near = arm.distance_rows(links, wanted)
            if len(near.distance):
                # the gradient of Σ (wanted − d)₊² / 2 is millimetres against the posture's radians:
                # a Gauss-Newton step opens the pairs at the rate the posture moves, and the posture
                # only takes what the near pairs leave free
                J = near.jacobian
                gram = J @ J.T + CLEARANCE_DAMPING * np.eye(len(J))
                prefer += J.T @ np.linalg.solve(gram, (wanted - near.distance) - J @ prefer)
            moved = np.clip(q + arm.hand_step(links, step, locked, align=(2, DOWN), preferred=prefer), lo, hi)
            moved[held] = q[held]
            q = moved
        return q

    def _score(self, q: np.ndarray, delta: np.ndarray, target: np.ndarray) -> tuple[bool, float, float]:
        """(hand on target within the success tilt, clearance capped at the wanted one, −error)."""
        position, rotation = self.ik.fk(q + delta)
        err = float(np.linalg.norm(np.array(position).reshape(-1) - target))
        tilt_ok = -float(rotation[2, 2]) >= np.cos(np.radians(SUCCESS_ANGLE_DEG))
        gap = float(self.env.arm.collision_distances(q + delta).min())
        return tilt_ok and err <= SUCCESS_POSITION_M / 4, min(gap, self.clearance), -err

    def _clear(self, q: np.ndarray, model: FaultModel, target: np.ndarray) -> np.ndarray:
        """Slide an IK pose along the hand's null space (position and approach axis held) until every
        link clears the margin: the IK knows the joint limits, not the distances."""
        arm, delta, locked = self.env.arm, model.offsets, sorted(model.frozen_at)
        lo, hi = np.maximum(arm.lower, arm.lower - delta), np.minimum(arm.upper, arm.upper - delta)
        for _ in range(CLEARING_STEPS):
            links = q + delta
            if arm.collision_distances(links).min() >= self.clearance:
                break
            hand = np.array(self.ik.fk(links)[0]).reshape(-1)
            push = arm.clearance_step(links, self.clearance + CLEARANCE_SLACK_M, gain=CLEARING_GAIN)
            q = np.clip(
                q + arm.hand_step(links, target - hand, locked, align=(2, DOWN), preferred=push), lo, hi
            )
        return q
