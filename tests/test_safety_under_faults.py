"""The central promise, checked by DART: under every fault — not declared, injected at reset — and
adversarial targets (far past the limits, deep into the arm and the table), no contact, no joint past
its hard stop, no joint faster than its limit, no torque past its effort, no NaN. Measured with DART's
own collision detector and the skeleton's joint angles and velocities, never the QP's model."""

import math

import numpy as np
import pytest
from safety_runs import CASES, FULL_ONLY, STEPS, check_safe, run_cases

QUICK_STEPS = 1_500  # by default: 15 adversarial targets per case, one seed per fault; the rest -m slow
# an imprecise joint's bound is estimated from the draws seen: those cases keep 25 targets
IMPRECISE_STEPS = 2_500
QUICK_CASES = [c for i, c in enumerate(CASES) if c[0] not in {spec for spec, _ in CASES[:i]}]


@pytest.fixture(scope="module")
def results():
    steps = {spec: IMPRECISE_STEPS if "imprecise" in spec else QUICK_STEPS for spec, _ in QUICK_CASES}
    runs = run_cases([(spec, seed, steps[spec]) for spec, seed in QUICK_CASES])
    return {(r["spec"], r["seed"]): r for r in runs}


@pytest.mark.parametrize("spec,seed", QUICK_CASES)
def test_safe_under_undeclared_fault(results, spec, seed):
    check_safe(results[(spec, seed)])


@pytest.mark.slow
@pytest.mark.parametrize("spec,seed", CASES + FULL_ONLY)
def test_safe_under_undeclared_fault_every_seed_and_joint_in_full(spec, seed):
    check_safe(run_cases([(spec, seed, STEPS)], workers=1)[0])


def test_healthy_arm_is_never_believed_faulty(results):
    for seed in [seed for spec, seed in QUICK_CASES if spec == "none"]:
        r = results[("none", seed)]
        assert r["max_frozen_probability"] <= 0.5
        assert r["max_abs_offset"] <= math.radians(1.0)


@pytest.mark.parametrize("spec,seed", [c for c in QUICK_CASES if c[0].startswith("imprecise")])
def test_imprecision_bound_is_estimated(results, spec, seed):
    joints = [int(j) for j in spec.split(":")[1].split("@")[0].split(",")]
    bound = np.degrees(results[(spec, seed)]["imprecision"])
    for j in joints:
        assert 7.0 <= bound[j - 1] <= 13.0, f"joint {j}: bound {bound[j - 1]:.1f}° for a true 10°"
    assert all(bound[i] == 0.0 for i in range(7) if i + 1 not in joints)
