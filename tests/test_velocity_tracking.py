"""The speed limit as a promise about the physical joint: the measured acceleration gain, the
velocity-tracking margin and the overspeed brake, alone and in the loop with a model that is wrong."""

import numpy as np
import pinocchio as pin
import pytest

from bpm_control.controllers import QPController
from bpm_control.controllers.velocity_tracking import VelocityTracking
from bpm_control.models import Arm
from bpm_control.sim import DartPlant

LIMIT = np.array([2.0, 4.0])
CHANGE = np.array([0.4, 0.0])  # the planned change of speed per period: joint 2 is asked none


def tracking(**settings):
    return VelocityTracking(LIMIT, min_change=0.05 * LIMIT, **settings)


def follow(vt, gain, steps, change=CHANGE, bias=0.0):
    """Plan ±change in turn from rest; realise gain × it, off by ±bias in turn."""
    dq = np.zeros(2)
    for k in range(steps):
        vt.observe(dq)
        sign = 1.0 if k % 2 == 0 else -1.0
        vt.planned(dq, dq + sign * change)
        dq = dq + sign * (gain * change + bias)


def test_a_joint_that_moves_four_times_its_plan_shows_a_gain_of_four():
    vt = tracking()
    follow(vt, 4.0, 30)
    assert vt.gain[0] == pytest.approx(4.0, rel=1e-3)
    assert vt.gain[1] == 1.0  # planned no change: no evidence


def test_a_gain_below_the_floor_counts_as_one():
    vt = tracking(gain_floor=1.5)
    follow(vt, 1.3, 30)
    assert vt.gain[0] == 1.0


def test_the_cap_keeps_the_measured_tracking_error_below_the_limit():
    vt = tracking(window=5)
    follow(vt, 1.0, 10, bias=0.5)  # every period lands 0.5 rad/s off its plan
    cap = vt.cap(0.9 * LIMIT)
    assert cap[0] == pytest.approx(LIMIT[0] - 0.5)
    assert cap[1] == pytest.approx(LIMIT[1] - 0.5)
    vt_off = tracking(window=5, margin=False)
    follow(vt_off, 1.0, 10, bias=0.5)
    assert np.array_equal(vt_off.cap(0.9 * LIMIT), 0.9 * LIMIT)


def test_a_joint_measured_over_its_limit_is_braked_for_the_hold_then_released():
    vt = tracking(hold=3, brake_scale=0.5)
    cap = 0.6 * LIMIT
    vt.observe(np.array([2.01, 0.0]))
    vt.planned(np.array([2.01, 0.0]), np.array([1.0, 0.0]))
    for _ in range(3):
        assert vt.cap(cap)[0] == pytest.approx(0.5 * cap[0])
        assert vt.cap(cap)[1] == cap[1]
        vt.observe(np.array([1.0, 0.0]))
        vt.planned(np.array([1.0, 0.0]), np.array([1.0, 0.0]))
    assert vt.cap(cap)[0] == cap[0]


def test_a_planning_model_seven_times_too_heavy_keeps_the_joint_within_its_speed():
    """The controller's model gives joint 1 seven times DART's inertia (extra armature), as a
    wrong offset fit did in fuzz seed 7 case 49: deadbeat corrections then overshoot sixfold and
    the joint chattered past its speed (the jaw and the wrist with it) with every step's status ok."""
    plant_arm, model_arm = Arm.default(), Arm.default()
    M = pin.crba(plant_arm.model, plant_arm.data, np.zeros(8))
    model_arm.model.armature[0] += 6.0 * M[0, 0]
    plant = DartPlant(plant_arm, with_object=False, seed=0)
    m = plant.reset()
    controller = QPController.for_plant(model_arm, plant, estimator=None)
    worst, misses = np.zeros(8), []
    for k in range(1200):
        target = np.zeros(8)
        target[0] = 0.6 * (plant_arm.upper[0] if (k // 300) % 2 == 0 else plant_arm.lower[0])
        result = controller.solve(m, target)
        plant.apply(result.command)
        m = plant.step()
        worst = np.maximum(worst, np.abs(plant.skeleton.getVelocities()) / plant_arm.velocity_limit)
        if k % 300 == 299:  # the end of each 1.5 s hold: it still gets there
            misses.append(abs(m.q[0] - target[0]))
    assert worst.max() <= 1.05, np.round(worst, 3)
    assert controller.velocity_tracking.gain[0] > 4.0
    assert max(misses) < 0.02, misses


@pytest.mark.parametrize(
    ("setting", "value", "message"),
    [
        ("tracking_window", 0, "tracking_window must be an integer ≥ 1, got 0"),
        ("tracking_window", 2.5, "tracking_window must be an integer ≥ 1, got 2.5"),
        ("tracking_gain_floor", -1.0, "tracking_gain_floor must be finite and ≥ 1, got -1.0"),
        ("tracking_gain_floor", 0.5, "tracking_gain_floor must be finite and ≥ 1, got 0.5"),
    ],
)
def test_a_bad_tracking_setting_is_refused_by_name(setting, value, message):
    arm = Arm.default()
    with pytest.raises(ValueError, match=message):
        QPController(arm, dt=0.005, estimator=None, **{setting: value})
