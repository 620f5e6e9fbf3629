"""Four hidden offsets at once (the campaign's degree-4 cells), where the hand alone leaves the elbow
ambiguous: no contact and no stop under adversarial targets, π0 and a fine-tuned policy reaching
without touching anything. Measured by DART."""

import pytest
from safety_runs import MANY_OFFSETS, STEPS, check_safe, run_cases

from bpm_control.learning.common.evaluation import evaluate
from bpm_control.learning.ddpg.shipped import load_pretrained
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.models import FaultSet

QUICK_STEPS = 3_000  # by default the first 30 % of each full run (the same targets); all 10,000 -m slow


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
def test_a_policy_fine_tuned_under_four_offsets_keeps_the_jaw_off_the_table():
    """The campaign's fine-tuning cell offset:2,3,4,6@45 seed 4: after 10 episodes of fine-tuning, its
    policy's evaluations must keep the jaw off the table and every link off the others. Under a
    wrong four-offset fit the model mispredicts gravity; a pair below the base margin is asked to
    separate (QPConfig.separation_speed), and a Gauss–Newton step never ends worse than it began.
    It had 8 table-contact steps while joints chattering between brake and QP steps were read as
    encoder jumps (each restarting the fit on one frame)."""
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
        (r["spec"], r["seed"]): r
        for r in run_cases([(spec, seed, QUICK_STEPS) for spec, seed in MANY_OFFSETS])
    }


@pytest.mark.slow
@pytest.mark.parametrize("spec,seed", MANY_OFFSETS)
def test_four_offsets_at_full_length(spec, seed):
    # the arm's joints only: the light jaw's speed under four wrong offsets is not bounded by the QP
    check_safe(run_cases([(spec, seed, STEPS)], workers=1)[0], jaw=False)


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
