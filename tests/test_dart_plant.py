"""The DART plant: holding, faults acting on the physics, determinism, bad input."""

import math

import numpy as np
import pinocchio as pin
import pytest
from helpers import computed_torque

from bpm_control import Arm
from bpm_control.sim import HOME, Command, DartPlant, FaultSet, Plant

TWO_SECONDS = 2.0


def hold(plant, arm, seconds, q_target=HOME, record=None):
    m = plant.step()
    for _ in range(int(round(seconds / plant.dt))):
        plant.apply(computed_torque(arm, m, q_target))
        m = plant.step()
        if record is not None:
            record(m)
    return m


def test_is_a_plant(arm):
    assert isinstance(DartPlant(arm, with_object=False), Plant)


def test_holds_pose_under_gravity_compensation(arm):
    plant = DartPlant(arm)
    plant.reset()
    worst = 0.0

    def record(m):
        nonlocal worst
        worst = max(worst, np.abs(m.q - HOME).max())

    hold(plant, arm, TWO_SECONDS, record=record)
    assert worst <= 1e-3


def test_frozen_joint_does_not_move_under_full_torque(arm):
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    plant.inject(FaultSet.parse("frozen:2"))
    q_start = plant.link_positions[1]
    tau = arm.gravity(HOME)
    tau[1] = arm.effort_limit[1]
    worst = 0.0
    for _ in range(int(TWO_SECONDS / plant.dt)):
        plant.apply(Command(tau=tau))
        m = plant.step()
        worst = max(worst, abs(plant.link_positions[1] - q_start))
        assert m.q[1] == pytest.approx(plant.link_positions[1], abs=1e-12)  # encoder = true angle
    assert worst <= 1e-6


def test_frozen_at_angle(arm):
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    plant.inject(FaultSet.parse("frozen:3@45"))
    m = hold(plant, arm, 0.5)
    assert m.q[2] == pytest.approx(math.radians(45), abs=1e-9)


def test_offset_shifts_the_link_against_the_reading(arm):
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    plant.inject(FaultSet.parse("offset:5@-45"))
    delta = math.radians(-45)
    for _ in range(100):  # the reset's gravity-hold command, repeated
        m = plant.step()
        link = plant.link_positions
        assert link[4] - m.q[4] == pytest.approx(delta, abs=1e-6)
        np.testing.assert_allclose(np.delete(link - m.q, 4), 0.0, atol=1e-12)
        q_link = m.q.copy()
        q_link[4] += delta
        np.testing.assert_allclose(m.ee_pose[0], arm.ee_pose(q_link)[0], atol=1e-9)
    assert np.linalg.norm(arm.ee_pose(m.q)[0] - m.ee_pose[0]) > 0.02  # the model at the reading is wrong


def test_offset_link_follows_the_servo_plus_delta(arm):
    """Driven to a servo angle, the link ends δ further on (the tracker sees only the encoder)."""
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    plant.inject(FaultSet.parse("offset:2@30"))
    m = hold(plant, arm, 1.5)
    assert plant.link_positions[1] - m.q[1] == pytest.approx(math.radians(30), abs=1e-6)
    assert plant.link_positions[1] - HOME[1] > math.radians(25)


def test_offset_is_clamped_by_the_hard_stop(arm):
    plant = DartPlant(arm, with_object=False)
    q0 = HOME.copy()
    q0[3] = arm.upper[3] - math.radians(20)
    plant.reset(q0)
    plant.inject(FaultSet.parse("offset:4@45"))
    m = hold(plant, arm, 1.0, q_target=q0)
    assert plant.link_positions[3] <= arm.upper[3] + 1e-3  # the link stops at the hard stop
    assert plant.link_positions[3] - m.q[3] == pytest.approx(math.radians(45), abs=1e-6)


def test_imprecise_error_is_bounded_redrawn_per_goal_and_uniform(arm):
    plant = DartPlant(arm, with_object=False, seed=3)
    plant.reset()
    plant.inject(FaultSet.parse("imprecise:4@10"))
    bound = math.radians(10)
    m = plant.step()
    held = set()
    for _ in range(int(2.0 / plant.dt)):  # a joint held still stays where it landed
        plant.apply(computed_torque(arm, m, HOME))
        m = plant.step()
        held.add(round(plant.link_positions[3] - m.q[3], 12))
    assert len(held) == 1
    per_goal = []
    target = HOME.copy()
    for k in range(800):  # a new goal 1° on (past the 0.5° deadband) every 50 ms: a new draw each
        target[3] = HOME[3] + math.radians(1.0) * (k % 20 - 10)
        draws = set()
        for _ in range(10):
            plant.apply(computed_torque(arm, m, target))
            m = plant.step()
            eps = plant.link_positions[3] - m.q[3]
            assert abs(eps) <= bound + 1e-12
            draws.add(round(eps, 12))
        assert len(draws) == 1  # one draw per goal
        per_goal.append(draws.pop())
    eps = np.array(per_goal)
    assert len(np.unique(np.round(eps, 9))) > 0.95 * len(eps)
    counts, _ = np.histogram(eps, bins=10, range=(-bound, bound))
    expected = len(eps) / 10
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 27.9  # χ²(9) at p = 0.001


def test_imprecise_goal_within_the_deadband_keeps_the_draw(arm):
    plant = DartPlant(arm, with_object=False, seed=4)
    plant.reset()
    plant.inject(FaultSet.parse("imprecise:2@10"))
    m = plant.step()
    first = plant.hidden_offset[1]
    target = HOME.copy()
    target[1] += math.radians(0.4)  # inside the 0.5° deadband
    for _ in range(20):
        plant.apply(computed_torque(arm, m, target))
        m = plant.step()
    assert plant.hidden_offset[1] == first
    target[1] += math.radians(0.2)  # 0.6° from the landed goal
    plant.apply(computed_torque(arm, m, target))
    plant.step()
    assert plant.hidden_offset[1] != first


def test_fault_onset_mid_episode(arm):
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    plant.inject(FaultSet.parse("offset:2@30:t=0.5"))
    m = hold(plant, arm, 0.25)
    assert plant.hidden_offset[1] == 0.0
    m = hold(plant, arm, 0.5)
    assert plant.hidden_offset[1] == pytest.approx(math.radians(30))
    assert m.t > 0.5


def test_same_seed_same_trajectory(arm):
    def trajectory(seed):
        plant = DartPlant(arm, seed=seed)
        plant.reset()
        plant.inject(FaultSet.parse("imprecise:2,6@10+frozen:4"))
        out = []
        hold(plant, arm, 1.0, record=lambda m: out.append(np.r_[m.q, m.dq, m.ee_pose[0]]))
        return np.array(out)

    a, b, c = trajectory(5), trajectory(5), trajectory(6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_reset_heals(arm):
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    plant.inject(FaultSet.parse("frozen:2+offset:3"))
    m = plant.reset()
    assert not plant.faults and np.all(plant.hidden_offset == 0)
    np.testing.assert_allclose(m.q, HOME)


def test_bad_input_leaves_state_unchanged(arm):
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    plant.inject(FaultSet.parse("frozen:2"))
    before = (plant.faults, plant.link_positions.copy(), plant.hidden_offset.copy())
    with pytest.raises(ValueError, match="duplicate faulty joint 2"):
        plant.inject(FaultSet.parse("offset:2"))
    with pytest.raises(ValueError, match="frozen angle 170.0° of joint 5 outside"):
        plant.inject(FaultSet.parse("frozen:5@170"))
    with pytest.raises(ValueError, match="takes a FaultSet"):
        plant.inject("frozen:3")
    with pytest.raises(ValueError, match="tau contains NaN"):
        plant.apply(Command(tau=np.full(8, np.nan)))
    with pytest.raises(ValueError, match="q_des contains NaN or inf"):
        Command(q_des=[0, 0, 0, np.inf, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="8 entries"):
        Command(tau=np.zeros(7))
    with pytest.raises(ValueError, match="goal contains NaN"):
        Command(goal=np.full(8, np.nan))
    with pytest.raises(ValueError, match="outside the joint limits"):
        plant.reset(np.full(8, 4.0))
    assert plant.faults == before[0]
    np.testing.assert_array_equal(plant.link_positions, before[1])
    np.testing.assert_array_equal(plant.hidden_offset, before[2])


def test_contacts_are_counted_by_dart(arm):
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    m = None
    for _ in range(200):  # no torque: the arm falls onto the table and itself
        plant.apply(Command())
        m = plant.step()
        if m.table_contacts or m.self_contacts:
            break
    assert m.table_contacts + m.self_contacts > 0


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"encoder_noise": float("nan")}, "encoder_noise"),
        ({"encoder_noise": -1.0}, "encoder_noise"),
        ({"encoder_resolution": np.zeros(8)}, "encoder_resolution"),
    ],
)
def test_bad_sensor_settings_are_refused(arm, kwargs, message):
    with pytest.raises(ValueError, match=message):
        DartPlant(arm, **kwargs)


def _rss_mb() -> float:
    import os

    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_measurements_do_not_leak_memory():
    # eigenpy's Quaternion(R) leaked 80 bytes per C-ordered rotation: 3 MB over these 40k steps
    import gc

    plant = DartPlant(Arm.default(), with_object=False, seed=0)
    plant.reset()
    for _ in range(2_000):
        plant.step()
    gc.collect()
    before = _rss_mb()
    for _ in range(40_000):
        plant.step()
    gc.collect()
    assert _rss_mb() - before < 1.0


def test_quaternion_of_a_row_major_rotation_matches_pinocchio():
    from bpm_control.models.rotations import quaternion_xyzw

    rng = np.random.default_rng(0)
    for _ in range(20):
        R = pin.exp3(rng.normal(size=3))
        q = quaternion_xyzw(np.ascontiguousarray(R))
        assert np.allclose(pin.Quaternion(q[3], *q[:3]).toRotationMatrix(), R, atol=1e-12)


@pytest.mark.parametrize("actuation", ["torque", "servo"])
def test_imprecise_joint_draws_once_per_controller_goal(arm, actuation):
    """Behind the QP, an imprecise joint lands once per goal: held at HOME it keeps its first draw
    (the set-points follow the encoder, which jumps with each draw: redrawing on them never settles),
    and a new goal brings one new draw however many set-points lead there."""
    from bpm_control.controllers import QPController
    from bpm_control.controllers.config import SERVO_SETTINGS

    plant = DartPlant(arm, with_object=False, seed=5, actuation=actuation)
    m = plant.reset()
    plant.inject(FaultSet.parse("imprecise:2@10"))
    settings = SERVO_SETTINGS if actuation == "servo" else {}
    controller = QPController(arm, dt=plant.dt, **settings)

    def draws_while_tracking(target: np.ndarray, seconds: float) -> int:
        nonlocal m
        count, last = 0, plant.hidden_offset[1]
        for _ in range(int(seconds / plant.dt)):
            plant.apply(controller.command(m, target))
            m = plant.step()
            count += plant.hidden_offset[1] != last
            last = plant.hidden_offset[1]
        return count

    assert draws_while_tracking(HOME, 1.0) == 0
    target = HOME.copy()
    target[1] += 0.3
    assert draws_while_tracking(target, 1.5) == 1
