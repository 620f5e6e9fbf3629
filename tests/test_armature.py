"""The servos' reflected rotor inertia, in every model: Pinocchio's armature, and DART's skeleton
driven so that it accelerates as the arm with its rotors does."""

import numpy as np
import pinocchio as pin
import pytest

from bpm_control.models import Command
from bpm_control.models.scene import HOME
from bpm_control.models.servo_models import AX12A, MX106, jaw_lever, joint_armature
from bpm_control.sim import DartPlant

SIM_DT = 0.0025


def test_each_joint_carries_its_servos_reflected_rotor_inertia(arm):
    mx, ax = MX106.gear_ratio**2 * MX106.rotor_inertia, AX12A.gear_ratio**2 * AX12A.rotor_inertia
    expected = [mx] * 3 + [ax] * 4
    assert arm.armature[:7] == pytest.approx(expected)
    assert arm.armature[7] == pytest.approx(ax / jaw_lever(20.0) ** 2)  # on the jaw's travel: 0.46 kg
    assert np.array_equal(arm.model.armature, joint_armature(jaw_force_limit=arm.effort_limit[7]))
    M_links = arm.mass_matrix(np.zeros(8)) - np.diag(arm.armature)
    light = [3, 5, 6, 7]  # joints 4, 6, 7 and the jaw: the rotors outweigh what they move many times
    assert (arm.armature[light] > 5 * np.diag(M_links)[light]).all()
    with pytest.raises(ValueError, match="jaw_force_limit must be finite and > 0, got 0.0"):
        jaw_lever(0.0)


def test_dart_accelerates_as_pinocchios_aba_with_armature_at_random_states(arm):
    """One DART step from random states and torques: the velocity change over the step equals
    Pinocchio's ABA with the armature, DART's joint damping taken implicitly as DART takes it
    ((M + I_a + h·D) q̈ = τ − D·q̇ − C), within 1e-6 of the state's largest acceleration (they reach
    hundreds of rad/s² here; the two articulated-body solves agree to ~1e-8 of it, as DART and
    Pinocchio do without armature)."""
    # without DART's velocity clamp: a step that would end past a joint's speed limit is clamped
    plant = DartPlant(arm, dt=SIM_DT, sim_dt=SIM_DT, with_object=False, velocity_clamp=False)
    rng = np.random.default_rng(0)
    model, data = arm.model.copy(), arm.model.createData()
    D = plant._damping
    model.armature = arm.armature + SIM_DT * D
    worst, checked = 0.0, 0
    while checked < 50:
        span = arm.upper - arm.lower
        q = rng.uniform(arm.lower + 0.1 * span, arm.upper - 0.1 * span)
        if arm.collision_distances(q).min() < 0.01:  # a contact's impulse would act too
            continue
        v = rng.uniform(-0.3, 0.3, arm.nq) * arm.velocity_limit
        tau = rng.uniform(-0.5, 0.5, arm.nq) * arm.effort_limit
        plant.reset(q)
        plant.skeleton.setVelocities(v)
        plant.apply(Command(q_des=q, tau=tau))
        plant.step()
        dart_acceleration = (plant.skeleton.getVelocities() - v) / SIM_DT
        expected = pin.aba(model, data, q, v, tau - D * v)
        worst = max(worst, float(np.max(np.abs(dart_acceleration - expected)) / np.max(np.abs(expected))))
        checked += 1
    assert worst <= 1e-6


def test_a_hard_stop_pushes_its_own_joint_only(arm):
    """Joint 4 driven into its lower stop from random states and torques: DART's stop pushes on
    joint 4 alone (its constraint force), and the step's accelerations are Pinocchio's ABA with the
    armature and the implicit dampers under the torques plus that force, within 1e-6. With the
    dampers left to DART its stop's impulse moved the bare links, and (h·D)·M⁻¹·f leaked into the
    wrist: 12–16 % of the largest acceleration."""
    plant = DartPlant(arm, dt=SIM_DT, sim_dt=SIM_DT, with_object=False, velocity_clamp=False)
    rng = np.random.default_rng(1)
    model, data = arm.model.copy(), arm.model.createData()
    D = plant._damping
    model.armature = arm.armature + SIM_DT * D
    worst = 0.0
    for _ in range(10):
        q = HOME.copy()
        q[3] = arm.lower[3]
        v = rng.uniform(-0.3, 0.3, arm.nq) * arm.velocity_limit
        tau = rng.uniform(-0.5, 0.5, arm.nq) * arm.effort_limit
        v[3], tau[3] = -0.5 * arm.velocity_limit[3], -0.5 * arm.effort_limit[3]
        plant.reset(q)
        plant.skeleton.setVelocities(v)
        plant.apply(Command(q_des=q, tau=tau))
        plant.step()
        stop = plant.skeleton.getConstraintForces()
        assert stop[3] > 1.0 and np.count_nonzero(stop) == 1
        dart_acceleration = (plant.skeleton.getVelocities() - v) / SIM_DT
        expected = pin.aba(model, data, q, v, tau - D * v + stop)
        worst = max(worst, float(np.max(np.abs(dart_acceleration - expected)) / np.max(np.abs(expected))))
    assert worst <= 1e-6


def test_without_the_armature_term_dart_would_accelerate_the_wrist_far_faster(arm):
    """The check above is not vacuous: the same torque on DART's bare skeleton moves joint 7 by a
    multiple of what the arm with its rotor does."""
    q = np.zeros(arm.nq)
    tau = np.zeros(arm.nq)
    plant = DartPlant(arm, dt=SIM_DT, sim_dt=SIM_DT, with_object=False)
    plant.reset(q)
    tau[:] = plant.skeleton.getGravityForces()
    tau[6] += 0.1
    plant.apply(Command(q_des=q, tau=tau))
    plant.step()
    with_rotor = plant.skeleton.getVelocities()[6] / SIM_DT
    plant._armature = np.zeros(arm.nq)
    plant.reset(q)
    plant.apply(Command(q_des=q, tau=tau))
    plant.step()
    bare = plant.skeleton.getVelocities()[6] / SIM_DT
    assert bare > 5 * with_rotor > 0


def test_the_chains_motion_does_not_fling_the_jaw():
    """Torque pulses on the wrist (each arm joint within its speed, DART's clamp off), the jaw given
    only its gravity: its gripper servo's rotor keeps it near where it was. A bare 15 g jaw is flung
    to 7× its speed limit."""
    plant = DartPlant(with_object=False, velocity_clamp=False)
    arm = plant.arm
    q0 = HOME.copy()
    q0[7] = 0.0175  # mid-stroke, clear of both stops
    plant.reset(q0)
    jaw = wrist = 0.0
    for k in range(200):
        tau = plant.skeleton.getGravityForces().copy()
        tau[3:7] += (1.0 if (k // 15) % 2 == 0 else -1.0) * 0.15 * arm.effort_limit[3:7]
        plant.apply(Command(q_des=plant.link_positions, tau=tau))
        plant.step()
        ratio = np.abs(plant.skeleton.getVelocities()) / arm.velocity_limit
        jaw, wrist = max(jaw, ratio[7]), max(wrist, ratio[:7].max())
    assert wrist > 0.8  # the wrist did move fast
    assert jaw < 0.5
