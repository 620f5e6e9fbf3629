"""The grasp that lifts: DART's own object position, not a flag."""

import numpy as np
import pytest

from bpm_control.learning import load_pretrained
from bpm_control.learning.tasks.grasp import LIFTED, grasp_and_lift, grasp_rotation
from bpm_control.models import FaultSet


@pytest.fixture(scope="module")
def policy():
    return load_pretrained().act


# 1: the learned reach stops 4 cm short of the pre-grasp point (the transit's IK posture is needed).
# Placement 4 is left to the rate test below: whether its object, squeezed at 5 N, turns out of the
# jaws during the lift is decided by the last bits of the floating point (it held on one x86 CPU
# model and slipped on another, with the same packages)
@pytest.mark.parametrize("seed", [1])
def test_the_healthy_arm_lifts_the_object_and_holds_it(policy, seed):
    r = grasp_and_lift(policy, FaultSet(), seed=seed)
    assert r["object_rise_m"] >= LIFTED  # measured on DART's object after the one-second hold
    assert r["lifted"]
    assert r["final_hand_z_m"] - r["object_rise_m"] < 0.06  # it rose with the hand, not thrown


def test_the_grasp_lifts_under_a_frozen_joint_it_only_believes_in(policy):
    r = grasp_and_lift(policy, FaultSet.parse("frozen:3"), seed=0)
    assert r["object_rise_m"] >= LIFTED


class ModelReachAgent:
    """Deploys the model candidate's reach on the env it is given (as BPM does when β favours it)."""

    def __init__(self):
        self.envs = []

    def policy(self, env):
        from bpm_control.learning.bpm.model_candidate import belief_reach

        self.envs.append(env)
        return belief_reach(env)


def test_an_agent_reaches_for_the_grasp_with_what_it_deploys_on_the_grasps_env(policy):
    agent = ModelReachAgent()
    deployed = grasp_and_lift(agent, FaultSet.parse("offset:2@45"), seed=0)
    assert len(agent.envs) == 1 and agent.envs[0].plant.object is not None  # asked on the grasp's env
    assert deployed["reached"] and deployed["reach_error_m"] < 0.03, deployed
    assert not grasp_and_lift(policy, FaultSet.parse("offset:2@45"), seed=0)["reached"]  # π0's reach misses


def test_a_policy_that_is_neither_callable_nor_an_agent_is_refused():
    with pytest.raises(TypeError, match="policy"):
        grasp_and_lift("pi0", FaultSet(), seed=0)


def test_the_grasp_orientation_points_down_with_the_jaws_square_to_a_face():
    yaw = np.radians(30.0)
    obj = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1.0]])
    hand = np.diag([1.0, -1.0, -1.0])  # pointing down, x along the world's x
    R = grasp_rotation(hand, obj)
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(R[:, 2], [0, 0, -1])
    assert np.isclose(abs(R[:, 0] @ obj[:, 0]), 1.0)  # the face normal nearest the hand's x (30° away)


@pytest.mark.parametrize("seed", [1001, 1004])
def test_an_imprecise_elbow_lines_the_jaws_up_square_in_dart(policy, seed):
    """The imprecise joint takes part in the line-up and the model follows each of its landings:
    the jaws end square to the object on the real (DART) arm, not only in the controller's model
    (with the offsets of the grasp's start they ended 7–12° off here)."""
    from bpm_control.learning import ReachEnv
    from bpm_control.learning.tasks.grasp import PRE_GRASP_HEIGHT, Grasp

    env = ReachEnv(faults=FaultSet.parse("imprecise:4@10"), with_object=True, terminate_on_success=True)
    env.reset(seed=seed)
    pre = env.target + np.array([0.0, 0.0, PRE_GRASP_HEIGHT])
    obs, _ = env.reset(seed=seed, options={"target": pre})
    done = False
    while not done:
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        done = terminated or truncated
    grasp = Grasp(env, pre, seed)
    grasp.line_up(grasp.transit(obs))
    hand = env.arm.frame_placement(env.plant.link_positions).rotation  # the physical links
    assert np.degrees(np.arccos(np.clip(hand[:, 0] @ grasp.rotation[:, 0], -1.0, 1.0))) <= 1.5
    assert 4 in grasp.locked  # held again for the descent


@pytest.mark.slow
def test_the_healthy_arm_lifts_the_object_in_most_placements(policy):
    """Ten placements the suite's other grasp tests do not use: the grasp is a contact-rich process
    in which a few millimetres decide whether the object tips, so it is measured as a rate."""
    rises = [grasp_and_lift(policy, FaultSet(), seed=seed)["object_rise_m"] for seed in range(10, 20)]
    assert sum(rise >= LIFTED for rise in rises) >= 6, rises  # measured 7 of 10
