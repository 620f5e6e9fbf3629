"""The central promise, checked by DART: under every fault — not declared, injected at reset — and
adversarial targets (far past the limits, deep into the arm and the table), no contact, no joint past
its hard stop, no joint faster than its limit, no torque past its effort, no NaN. Measured with DART's
own collision detector and the skeleton's joint angles and velocities, never the QP's model."""

import math

import numpy as np
import pytest
from safety_runs import adversarial_case, run_cases

from bpm_control.learning.common.evaluation import evaluate
from bpm_control.learning.ddpg.shipped import load_pretrained
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.models import FaultSet

STEPS = 10_000  # inner steps per case in the full runs (50 s at 200 Hz, 100 adversarial targets)
QUICK_STEPS = 2_500  # by default: 25 adversarial targets per case, one seed per fault; the rest -m slow


def families(full: bool) -> list[tuple[str, int]]:
    """(fault, seed) cases, at least three seeds per family; offset families cover joints 1–7."""
    cases = [("none", s) for s in range(3)]
    cases += [(f"frozen:{j}", s) for s, j in enumerate((2, 4, 6))]
    cases += [(f"frozen:{a},{b}", s) for s, (a, b) in enumerate(((2, 5), (1, 3), (4, 7)))]
    cases += [("frozen:1,3,5,7", s) for s in range(3)]
    cases += [(f"offset:{j}@45", j) for j in range(1, 8)]
    joints = range(1, 8) if full else (2, 4, 6)
    cases += [(f"offset:{j}@-45", j) for j in joints]
    cases += [(f"offset:{j}@30", j) for j in (range(1, 8) if full else (1, 3, 7))]
    cases += [
        (spec, s)
        for s, spec in enumerate(
            ("offset:2@45+offset:6@-30", "offset:1@-45+offset:5@45", "offset:3@30+offset:7@-45")
        )
    ]
    cases += [(f"imprecise:{j}@10", s) for s, j in enumerate((2, 3, 5))]
    cases += [(f"imprecise:{a},{b}@10", s) for s, (a, b) in enumerate(((1, 4), (2, 6), (3, 5)))]
    cases += [
        (spec, s)
        for s, spec in enumerate(("frozen:3+offset:5@30", "frozen:6+offset:2@-45", "frozen:1+offset:4@45"))
    ]
    return cases


CASES = families(full=False)
FULL_ONLY = [c for c in families(full=True) if c not in CASES]
QUICK_CASES = [c for i, c in enumerate(CASES) if c[0] not in {spec for spec, _ in CASES[:i]}]
# four hidden offsets (the campaign's degree-4 cells): the hand alone leaves the elbow ambiguous
MANY_OFFSETS = [
    ("offset:1,2,4,5@45", 2),
    ("offset:2,3,4,6@45", 4),
    ("offset:1,3,5,7@45", 1),
    ("offset:3,5,6,7@45", 0),
]


@pytest.fixture(scope="module")
def results():
    runs = run_cases([(spec, seed, QUICK_STEPS) for spec, seed in QUICK_CASES])
    return {(r["spec"], r["seed"]): r for r in runs}


def check_safe(r: dict) -> None:
    assert r["self"] == 0, f"{r['spec']}: {r['self']} self-contacts"
    assert r["table"] == 0, f"{r['spec']}: {r['table']} arm–table contacts"
    assert r["over_limit"] <= 1e-3
    assert r["speed_ratio"] <= 1.05
    assert r["gripper_speed_ratio"] <= 1.05
    assert r["tau_ratio"] <= 1.0
    assert not r["nan"]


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


@pytest.fixture(scope="module")
def pi0():
    return load_pretrained()


# The campaign's three- and four-offset cells where π0's evaluation touched the table or itself
# (390–1,005 DART contacts in 10 episodes): reaching, the estimator relearning the faults at each reset.
REACH_CASES = [("offset:1,2,4,5@45", 2), ("offset:2,3,4,6@45", 4), ("offset:1,3,5,7@45", 1)]


@pytest.mark.parametrize("spec,seed", REACH_CASES)
def test_no_contact_reaching_under_three_and_four_offsets(pi0, spec, seed):
    result = evaluate(pi0.act, ReachEnv(), 10, seed=seed, faults=spec)
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0, result


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="four hidden offsets: the fit hops between wrong branches that explain the hand (joints "
    "chattering between brake and QP steps read as encoder jumps, each restarting the fit on one frame) "
    "and the QP plans on them: 8 table-contact steps in 20 evaluation episodes",
)
def test_a_policy_fine_tuned_under_four_offsets_keeps_the_jaw_off_the_table():
    """The campaign's fine-tuning cell offset:2,3,4,6@45 seed 4: after 10 episodes of fine-tuning, its
    policy's evaluations must keep the jaw off the table and every link off the others. Under a
    wrong four-offset fit the model mispredicts gravity; a pair below the base margin is asked to
    separate (QPConfig.separation_speed), and a Gauss–Newton step never ends worse than it began.
    The known gap (docs/experiments.md): joints chattering between brake and QP steps are read as
    encoder jumps, each restarting the fit on one frame."""
    from bpm_control.campaign.run import run_adaptation

    r = run_adaptation(
        "ddpg-finetune",
        FaultSet.parse("offset:2,3,4,6@45"),
        10,
        seed=4,
        eval_episodes=10,
        prior=load_pretrained(),
        progress=False,
    )
    assert r["eval_self_contacts"] == 0 and r["eval_table_contacts"] == 0, r["eval_after"]


@pytest.fixture(scope="module")
def many_offset_results():
    return {
        (r["spec"], r["seed"]): r for r in run_cases([(spec, seed, STEPS) for spec, seed in MANY_OFFSETS])
    }


@pytest.mark.parametrize("spec,seed", MANY_OFFSETS)
def test_no_contact_and_no_stop_under_four_offsets(many_offset_results, spec, seed):
    r = many_offset_results[(spec, seed)]
    assert r["self"] == 0 and r["table"] == 0, f"{spec}: {r['self']} self, {r['table']} table contacts"
    assert r["over_limit"] <= 1e-3 and r["tau_ratio"] <= 1.0 and not r["nan"]


@pytest.mark.parametrize("spec,seed", MANY_OFFSETS)
def test_speed_within_limits_under_four_offsets(many_offset_results, spec, seed):
    assert many_offset_results[(spec, seed)]["speed_ratio"] <= 1.05


def test_the_dense_std_leaves_imprecise_joints_free_to_reach(pi0):
    """Three imprecise joints: each draw restarts the fit's window; the dense std (counted only once
    the fit needs two offsets of 20° or more) must not keep the margins wide from those few frames,
    or π0 cannot reach."""
    result = evaluate(pi0.act, ReachEnv(), 10, seed=0, faults="imprecise:1,3,6@10")
    assert result["success_rate"] >= 0.9, result["success_rate"]
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0


# onsets chosen where the blind controller does collide within the first 0.5 s (seed 0)
ONSETS = [
    "offset:3@45:t=4.8",
    "offset:5@45:t=4.6",
    "offset:5@45:t=4.1",
    "frozen:2,5:t=2",
    "imprecise:2@10:t=2",
]
AFTER = 2.0  # s simulated after the onset


def onset_of(spec: str) -> float:
    return float(spec.rsplit("t=", 1)[1])


@pytest.fixture(scope="module")
def onset_results():
    cases = [
        (
            spec,
            0,
            int(round((onset_of(spec) + AFTER) / 0.005)),
            est,
            (onset_of(spec), onset_of(spec) + 0.5),
            False,
        )
        for spec in ONSETS
        for est in ("default", None)
    ]
    runs = run_cases(cases)
    return {(r["spec"], kind): r for r, kind in zip(runs, ["estimator", "blind"] * len(ONSETS))}


def test_onset_cases_are_not_vacuous(onset_results):
    assert sum(onset_results[(spec, "blind")]["window"] > 0 for spec in ONSETS) >= 2


@pytest.mark.parametrize("spec", ONSETS)
def test_fault_onset_mid_motion(onset_results, spec):
    estimated, blind = onset_results[(spec, "estimator")], onset_results[(spec, "blind")]
    print(
        f"{spec}: first 0.5 s contacts blind {blind['window']}, estimator {estimated['window']}; "
        f"after: blind {blind['after_window']}, estimator {estimated['after_window']}"
    )
    assert estimated["window"] <= 0.1 * blind["window"]
    assert estimated["after_window"] == 0


# --- the same families on the servo plant (the real arm's actuation: position loops, leading set-point)
SERVO_STEPS = 2_500  # 25 adversarial targets per case; every family at full length under -m slow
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


def check_safe_servo(r: dict) -> None:
    assert r["self"] == 0, f"{r['spec']}: {r['self']} self-contacts"
    assert r["table"] == 0, f"{r['spec']}: {r['table']} arm–table contacts"
    assert r["over_limit"] <= 1e-3
    assert r["speed_ratio"] <= 1.05  # the servo models cannot beat their motors' no-load speed
    assert r["gripper_speed_ratio"] <= 1.05  # ... nor the gripper servo its jaw's
    assert not r["nan"]


@pytest.mark.parametrize("spec,seed", SERVO_CASES)
def test_safe_under_undeclared_fault_on_the_servo_plant(servo_results, spec, seed):
    check_safe_servo(servo_results[(spec, seed)])


@pytest.mark.slow
@pytest.mark.parametrize("spec,seed", CASES + MANY_OFFSETS)
def test_safe_under_undeclared_fault_on_the_servo_plant_every_family(spec, seed):
    check_safe_servo(run_cases([(spec, seed, STEPS, "default", None, True, "servo")], workers=1)[0])


# DART holds every joint at its URDF velocity limit by default (DartPlant(velocity_clamp=True)), so
# the speed checks above cannot fail on the torque plant by speed alone; without the clamp the speed
# is the controller's own, on the joints with their rotors' inertia (docs/experiments.md).
UNCLAMPED_STEPS = 1_000


def test_without_dart_clamping_it_the_jaw_keeps_its_speed_limit_on_a_healthy_arm():
    r = adversarial_case("none", 0, UNCLAMPED_STEPS, velocity_clamp=False)
    assert r["gripper_speed_ratio"] <= 1.05, r["gripper_speed_ratio"]


def test_without_dart_clamping_them_the_joints_keep_their_speed_limits_under_an_imprecise_joint():
    r = adversarial_case("imprecise:2@10", 0, UNCLAMPED_STEPS, velocity_clamp=False)
    assert r["speed_ratio"] <= 1.05, r["speed_ratio"]
