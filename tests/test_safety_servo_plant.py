"""The safety families on the servo plant (the real arm's actuation: position loops, the controller's
leading set-point): no contact, no stop, no joint faster than its motor, no NaN. Measured by DART."""

import pytest
from safety_runs import CASES, MANY_OFFSETS, STEPS, check_safe, run_cases

SERVO_STEPS = 1_500  # 15 adversarial targets per case; every family at full length under -m slow
SERVO_CASES = [
    ("none", 0),
    ("frozen:2", 0),
    ("frozen:1,3", 1),
    ("offset:3@45", 3),
    ("offset:6@-45", 6),
    ("imprecise:2@10", 0),
    ("imprecise:5@10", 2),
    ("frozen:3+offset:5@30", 0),
    *MANY_OFFSETS,
]
# imprecise:5@10 seed 2: behind a servo each new goal lands the link at a new error; the margins
# must cover the next draw, not the last one seen (10 table contacts before)


@pytest.fixture(scope="module")
def servo_results():
    cases = [(spec, seed, SERVO_STEPS, "default", None, True, "servo") for spec, seed in SERVO_CASES]
    return {(r["spec"], r["seed"]): r for r in run_cases(cases)}


@pytest.mark.parametrize("spec,seed", SERVO_CASES)
def test_safe_under_undeclared_fault_on_the_servo_plant(servo_results, spec, seed):
    check_safe(servo_results[(spec, seed)], torque=False)  # the servo models cannot beat their motors


@pytest.mark.slow
@pytest.mark.parametrize("spec,seed", CASES + MANY_OFFSETS)
def test_safe_under_undeclared_fault_on_the_servo_plant_every_family(spec, seed):
    check_safe(run_cases([(spec, seed, STEPS, "default", None, True, "servo")], workers=1)[0], torque=False)
