"""Faults that strike mid-motion, and the speed limits without DART's velocity clamp: measured by
DART's collision detector and the skeleton's joint velocities."""

import pytest
from safety_runs import adversarial_case, run_cases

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
