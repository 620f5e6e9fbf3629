"""The DART servo plant (per-model position loops) and the controller's leading set-point."""

from dataclasses import replace

import numpy as np
import pytest

from bpm_control import Arm
from bpm_control.controllers import QPController
from bpm_control.controllers.config import SERVO_SETTINGS
from bpm_control.models.servo_models import PHYSICS, ServoBank, servo_loop_constants
from bpm_control.sim import HOME, Command, DartPlant


@pytest.mark.parametrize("model", ["MX-106", "AX-12A"])
def test_servo_loop_stalls_at_its_torque_limit_and_runs_out_at_no_load_speed(model):
    bank = ServoBank((model,), torque_limit=0.5)
    bank.reset(np.zeros(1))
    physics = PHYSICS[model]
    drive = bank.drive(np.array([1.0]), None, np.zeros(1), dt=1.0)  # far from the goal: saturated
    assert drive.total(np.zeros(1), np.zeros(1))[0] == pytest.approx(0.5 * physics.stall_torque)
    # at no-load speed × torque limit the motor's torque–speed line gives no torque left
    v = np.array([0.5 * physics.no_load_speed])
    assert drive.total(np.zeros(1), v)[0] == pytest.approx(0.0, abs=1e-9)
    small = bank.drive(np.array([0.0]), None, np.array([0.0]), dt=1.0)  # at the goal: no drive
    assert small.total(np.zeros(1), np.zeros(1))[0] == pytest.approx(0.0, abs=1e-9)


def test_servo_constants_follow_the_register_units():
    k, b = servo_loop_constants(("MX-106", "AX-12A"))
    mx, ax = PHYSICS["MX-106"], PHYSICS["AX-12A"]
    assert k[0] == pytest.approx(mx.stall_torque * (mx.p_gain / 8) / (1023 * mx.rad_per_tick))
    assert k[1] == pytest.approx(ax.stall_torque * (1 - ax.punch / 1023) / (ax.slope * ax.rad_per_tick))
    assert b == pytest.approx([mx.stall_torque / mx.no_load_speed, ax.stall_torque / ax.no_load_speed])


@pytest.mark.parametrize("joint", [2, 5])
def test_servo_step_response_stays_within_the_model_speed(joint):
    """A 0.5 rad goal step on an MX-106 (joint 2) and an AX-12A (joint 5) joint, straight to the plant."""
    plant = DartPlant(with_object=False, actuation="servo")
    plant.reset()
    goal = HOME.copy()
    goal[joint - 1] += 0.5
    speeds, q = [], None
    for _ in range(200):  # 1 s
        plant.apply(Command(q_des=goal, dq_des=np.zeros(8), tau=np.zeros(8)))
        m = plant.step()
        speeds.append(abs(m.dq[joint - 1]))
        q = m.q
    model = PHYSICS[plant.servos.models[joint - 1].name]
    assert max(speeds) <= model.no_load_speed * 1.02
    assert max(speeds) >= 0.3 * model.no_load_speed  # it did run, not crawl
    assert abs(q[joint - 1] - goal[joint - 1]) <= 0.05  # a P loop droops a little under gravity


def test_leading_setpoint_reaches_a_half_radian_target_within_a_second():
    arm = Arm.default()
    plant = DartPlant(arm, with_object=False, actuation="servo")
    m = plant.reset()
    controller = QPController(arm, dt=plant.dt, **SERVO_SETTINGS)
    target = m.q.copy()
    target[2] += 0.5  # joint 3 (MX-106)
    reached = None
    for _k in range(200):
        r = controller.solve(m, target)
        plant.apply(r.command)
        m = plant.step()
        if reached is None and abs(m.q[2] - target[2]) <= 1e-2:
            reached = m.t
    assert reached is not None and reached <= 1.0, f"joint 3 at {m.q[2]:.3f}, target {target[2]:.3f}"
    # the same controller one period ahead (q + v·dt) leaves a position servo nearly where it was
    plant.reset()
    m = plant.step()
    lagging = QPController(arm, dt=plant.dt)  # (told nothing of the plant: it would refuse the measurement)
    for _ in range(100):
        plant.apply(lagging.solve(replace(m, actuation=None), target).command)
        m = plant.step()
    assert abs(m.q[2] - target[2]) > 0.3


def test_bad_actuation_is_refused_by_name():
    with pytest.raises(ValueError, match="actuation='hydraulic'"):
        DartPlant(actuation="hydraulic")
    with pytest.raises(ValueError, match="unknown servo model 'XL-320'"):
        ServoBank(("XL-320",))


def test_the_gripper_servo_profiles_its_goal_and_squeezes_when_blocked():
    from bpm_control.models.gripper_servo import GripperServo

    servo, dt = GripperServo(speed=0.05, max_force=20.0), 0.001
    mass = Arm.default().mass_matrix(HOME)[7, 7]  # the 15 g jaw and its servo's rotor (0.47 kg)
    q = dq = fastest = 0.0
    at = {}
    for k in range(1000):  # free jaw toward a goal 35 mm away: it follows the 0.05 m/s profile
        f = servo.force(q, dq, 0.035, dt)
        dq += f / mass * dt
        q += dq * dt
        fastest = max(fastest, abs(dq))
        at[k + 1] = q
    assert fastest <= 0.05 * 1.05  # its acceleration within what the force gives: no catching up
    assert 0.0045 < at[100] < 0.0052  # ≈ 0.1 s at 0.05 m/s, 10 ms of it accelerating
    assert at[1000] == pytest.approx(0.035, abs=3e-4)
    blocked = GripperServo(speed=0.05, max_force=20.0)
    for _ in range(1000):  # held at 0 by an object: the profile runs on, the force caps
        f = blocked.force(0.0, 0.0, 0.035, dt, max_force=5.0)
    assert f == pytest.approx(5.0)
    with pytest.raises(ValueError, match="speed"):
        GripperServo(speed=float("nan"))
    with pytest.raises(ValueError, match="acceleration must be finite and > 0, got -1.0"):
        GripperServo(speed=0.05, acceleration=-1.0)


def test_a_controller_made_for_a_servo_plant_tracks_it_and_one_made_for_torque_is_refused(arm):
    """QPController.for_plant takes the plant's period and actuation: on DART's servo plant the
    leading set-point brings a joint to its target; a controller set up for a torque plant refuses
    the servo plant's measurement at the first step, naming both."""
    plant = DartPlant(arm, with_object=False, actuation="servo")
    m = plant.reset()
    with pytest.raises(ValueError, match="set up for torque actuation.*from a servo plant.*for_plant"):
        QPController(arm, dt=plant.dt).solve(m, HOME)
    controller = QPController.for_plant(arm, plant)
    target = HOME.copy()
    target[2] += 0.4
    for _ in range(int(round(1.5 / plant.dt))):
        plant.apply(controller.solve(m, target).command)
        m = plant.step()
    assert abs(m.q[2] - target[2]) <= 0.03


@pytest.mark.parametrize("servo_reach", [True, False])
def test_the_plan_asks_each_servo_only_for_a_goal_its_reference_reaches_within_the_period(arm, servo_reach):
    """A far target for every joint on the servo plant: with the reach rows each period's goal is
    where the servo's own speed-limited reference gets by the period's end, so the torque the QP
    planned is the one the loop delivers; without them the planned accelerations' feedforward puts
    the goal 0.47 rad beyond the reference, which lags it for tens of periods."""
    plant = DartPlant(arm, with_object=False, actuation="servo")
    m = plant.reset()
    controller = QPController.for_plant(arm, plant, servo_reach=servo_reach)
    target = HOME.copy()
    target[:7] += np.array([0.8, -0.5, 0.6, 0.8, -0.8, 0.8, 0.5])
    gap = 0.0
    for _ in range(300):
        r = controller.solve(m, target)
        plant.apply(r.command)
        m = plant.step()
        gap = max(gap, float(np.abs(np.asarray(r.command.q_des)[:7] - plant.servos.reference).max()))
    assert np.abs(m.q[:7] - target[:7]).max() < 1e-2
    if servo_reach:
        assert gap < 1e-3
    else:
        assert gap > 0.3
