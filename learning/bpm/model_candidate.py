"""A model-based candidate behaviour for BPM: the reach the safety layer's own fault belief implies.

The QP's fault estimator infers, from the encoders and the camera, which joints are frozen and how
far each link sits from its encoder (`FaultBelief`; never the injected faults). This candidate
plans the reach with the fault-aware IK under that belief (`ModelReach`) and replans as the belief
moves within the episode (it starts empty at each reset). Drawn by Thompson sampling, it acts alone
for the episode, like the learner; what it achieves is evidence in β and its transitions train the
learner (plain DDPG transitions).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from bpm_control.learning.common.model_reach import FaultModel, ModelReach
from bpm_control.models import NQ

REPLAN_TOLERANCE_RAD = math.radians(2.0)  # an offset estimate moving further replans the goal pose


def belief_fault_model(env) -> Callable[[np.ndarray], FaultModel]:
    """The safety layer's latest fault belief (`env.fault_belief`, what `info["fault_belief"]` holds)
    as a FaultModel (frozen joints held where their encoders read)."""
    reach_env = env.unwrapped

    def model(q: np.ndarray) -> FaultModel:
        belief = reach_env.fault_belief
        if belief is None:
            return FaultModel()
        faults = belief.faults()
        return FaultModel(
            faults.offset_vector(NQ), {f.joint: float(q[f.index]) for f in faults.of_mode("frozen")}
        )

    return model


def belief_reach(env) -> ModelReach:
    """The model candidate's policy on `env`."""
    return ModelReach(env, belief_fault_model(env), replan_tolerance_rad=REPLAN_TOLERANCE_RAD)
