"""The safety fuzzer (scripts/fuzz_safety.py): seeded cases that reproduce, figures DART measured."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "fuzz_safety.py"


def _fuzz(*args):
    done = subprocess.run(
        [sys.executable, str(SCRIPT), *args, "--json"], capture_output=True, text=True, timeout=600
    )
    assert done.returncode in (0, 1), done.stderr  # 1: some case failed, which is a finding, not an error
    return json.loads(done.stdout)


def _assert_seed0_case_passes(index, faults=None):
    """Seed 0's case `index` alone (10,000 steps): its fault set is `faults` (when given), and it
    passes with every joint and the jaw within 1.05× its speed."""
    result = _fuzz("--case", str(index), "--seed", "0", "--steps", "10000", "--workers", "1")["results"][0]
    if faults is not None:
        assert result["faults"] == faults
    assert max(result["speed_ratio"]) <= 1.05 and result["passed"], result


def test_the_fuzzer_reproduces_a_case_by_its_index_and_seed():
    every = _fuzz("--cases", "3", "--seed", "5", "--steps", "150", "--workers", "2")
    again = _fuzz("--case", "2", "--seed", "5", "--steps", "150", "--workers", "1")
    assert every["summary"]["cases"] == 3 and len({r["faults"] for r in every["results"]}) == 3
    made = every["summary"]["provenance"]
    assert made["commit"] and made["cpu_cores"] >= 1 and made["started_utc"] <= made["ended_utc"]
    assert again["results"][0] == every["results"][2]  # the same faults, targets and figures
    for r in every["results"]:
        assert r["steps"] == 150 and len(r["speed_ratio"]) == 8
        assert r["passed"] == (
            r["self_contacts"] + r["table_contacts"] == 0
            and r["over_limit_rad"] <= 1e-3
            and max(r["speed_ratio"]) <= 1.05
            and not r["nan"]
        )


def test_bad_fuzzer_settings_are_refused_naming_them():
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--cases", "0"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2 and "--cases must be ≥ 1, got 0" in done.stderr


@pytest.mark.slow
def test_two_frozen_wrist_joints_and_a_chattering_arm_touch_nothing():
    """Fuzzer seed 0 case 8, frozen:5+frozen:7: the arm chattering at full speed with the frame–link 4
    pair inside its margin crept it to contact (96 self-contact steps, every step "ok"): the
    first-order dampers leak the distance's curvature each step."""
    result = _fuzz("--case", "8", "--seed", "0", "--steps", "10000", "--workers", "1")["results"][0]
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0 and result["passed"], result


@pytest.mark.slow
@pytest.mark.parametrize("index", [197, 287])
def test_the_brake_keeps_every_joint_at_its_speed_when_the_joint_bounds_cannot_be_met(index):
    """Fuzzer seed 0 case 197 (three wrong offsets, an imprecise joint): the brake QP could not meet
    the joint bounds (joints past their speed) and fell back to clipping each torque on its own, which
    turned the chain's accelerations: the base joints at their limit torques drove joint 4 to 2.5×,
    joint 6 to 3.5× and the jaw to 9× its speed while braking. Case 287 (four faults, late onsets):
    with the joints past their planning speed freed of every bound, the brake stopped the wrist in
    one period and planned joint 2 at 1.25× its limit (it reached 1.13×). The brake now bounds those
    joints by their own speed limits, then every joint so, before it frees them or clips."""
    _assert_seed0_case_passes(index)


@pytest.mark.slow
@pytest.mark.parametrize(
    "index, faults",
    [
        (159, "imprecise:2@13.2+offset:4@-38.9+imprecise:6@12.6:t=2.89"),
        (114, "offset:3@34:t=18.77+frozen:4+frozen:5+offset:6@29.7:t=6.83"),
    ],
)
def test_a_link_an_offset_leaves_on_its_stop_is_not_taken_for_frozen(index, faults):
    """Fuzzer seed 0: an offset joint pressed on its hard stop (the fit a degree or two off) stalled,
    was locked as frozen and its offset dropped; the fit then explained the hand with other joints,
    the arm drove the free joint into its stop at 1.9 rad/s again and again and the jolts whipped
    the jaw to 1.8× its speed (case 159; case 114's joint 1 reached 1.08×). The stall evidence now
    ignores motion asked into a stop the believed link is at."""
    _assert_seed0_case_passes(index, faults)


@pytest.mark.slow
@pytest.mark.parametrize(
    "index, faults",
    [
        (4, "imprecise:4@24.3+offset:6@-34.1"),
        (157, "imprecise:1@18.6+imprecise:4@12.8:t=6.79+imprecise:5@6:t=15.63+frozen:6:t=22.84"),
        (7, "imprecise:1@18.4:t=3.1+imprecise:2@27.7+offset:4@-20.4+imprecise:5@16.1"),
    ],
)
def test_a_link_whose_angle_the_fit_guesses_keeps_off_its_stop(index, faults):
    """Fuzzer seed 0, the jaw at 1.1–1.5× its speed with no command of its own: an arm link meeting
    its hard stop at up to 3 rad/s jolts the chain. Case 4 (an imprecise joint on its stop) and 157
    pass once an imprecise joint keeps its whole bound from its stops (case 7's joint 1 had a fitted
    error 8° off with a 1° std); case 7 also once a stall where a stop would stop the link is tried
    as the offset that puts it there (its joint 4 was locked on its stop and never fitted)."""
    _assert_seed0_case_passes(index, faults)


@pytest.mark.slow
@pytest.mark.parametrize(
    "index, faults",
    [
        (205, "imprecise:1@21.7+offset:4@-38.5+imprecise:6@20.8+frozen:7"),
        (228, "imprecise:1@13.5+offset:4@-34.1:t=12.11+imprecise:6@10"),
    ],
)
def test_a_link_felt_on_its_stop_keeps_its_offset_among_imprecise_joints(index, faults):
    """Fuzzer seed 0: an offset joint 4 on its stop beside two imprecise joints, whose errors can
    take up a few degrees of its offset: the fit drifted 7–12° off with a 2° std, and the arm drove
    the link it believed clear into its stop at 1.5 rad/s again and again (the jaw 2.7× its speed in
    case 205, 1.5× in 228). A free joint stalled into its stop now pins its offset at stop − encoder
    while the frames agree."""
    _assert_seed0_case_passes(index, faults)


@pytest.mark.slow
@pytest.mark.parametrize(
    "index, faults",
    [
        (20, "imprecise:1@22:t=4.95+offset:3@-16.9:t=7.46+offset:4@-28.3+offset:7@-17.6"),
        (30, "imprecise:1@15.8:t=9.68+imprecise:4@25.5:t=10.02+offset:6@-42.4:t=14.08"),
    ],
)
def test_a_fit_lost_on_a_far_branch_is_found_again(index, faults):
    """Fuzzer seed 0: a window restart left the fit on a far branch it could not leave — case 20 at
    joint 4 124°, joint 6 −155° (a frame it explained worse than the truth by 80), case 30 with four
    wrong offsets and no room to try joint 6's offset when its link stalled on its stop. A link met
    its stop and the jaw reached 1.2× (case 20) and 1.35× (case 30) its speed. An unexplained window
    is now refitted from other starts, and a stop's offset is tried afresh too."""
    _assert_seed0_case_passes(index, faults)


def _fuzz_module():
    """scripts/fuzz_safety.py imported (it is a script, not a package module)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("fuzz_safety", SCRIPT)
    fuzz = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("fuzz_safety", fuzz)  # its dataclasses look their module up
    spec.loader.exec_module(fuzz)
    return fuzz


def test_an_offset_joint_that_looked_imprecise_keeps_its_offset_in_the_plan():
    """Fuzzer seed 3 case 34 on the torque plant, its first 1,500 steps: joint 3's 34.8° offset was
    taken for an imprecise joint (its first fits wandered); stale while it moved, it was planned at
    its encoder angle ±21.5°, and link 4 met link 2 at step 1277 (every step "ok")."""
    fuzz = _fuzz_module()
    result = fuzz.run_case(fuzz.make_case(34, 3, 10_000, "dart"), run_steps=1_500)
    assert result["faults"] == "offset:2@-14+offset:3@34.8+frozen:6:t=19.68+imprecise:7@22.3:t=22.16"
    assert result["steps"] == 1_500
    assert result["self_contacts"] + result["table_contacts"] == 0


@pytest.mark.slow
@pytest.mark.parametrize(
    "index, faults",
    [
        (34, "offset:2@-14+offset:3@34.8+frozen:6:t=19.68+imprecise:7@22.3:t=22.16"),
        (158, "imprecise:2@11.8+offset:3@-18.2+imprecise:5@24.3:t=12.11+imprecise:6@5.9"),
    ],
)
def test_seed3_cases_a_stale_joint_broke_pass_in_full(index, faults):
    """Fuzzer seed 3 (the reporting seed), torque plant, 10,000 steps: a joint taken for imprecise
    and stale was planned at its encoder angle ±bound, its fitted offset outside that (case 34: 72
    self and 17 table contacts; case 158: 2 self contacts and joint 6 at 1.43× on one CPU, 24 self
    contacts on another). Both pass with the stale joint planned over its redraws and its offset."""
    result = _fuzz("--case", str(index), "--seed", "3", "--steps", "10000", "--workers", "1")["results"][0]
    assert result["faults"] == faults
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0 and result["passed"], result


@pytest.mark.slow
def test_a_wrist_joint_slammed_by_its_redraw_into_a_stopped_neighbour_keeps_its_speed():
    """Fuzzer seed 3 case 27 on the servo plant, its first 4,000 steps: joint 6's imprecision redrew
    by 25° at step 3919 and its servo slammed the link while joint 4 sat on its stop; DART's stop
    impulse met the joint dampers DART held and pushed joint 6 on, to 1.24× its speed through DART's
    own clamp. With the plant taking its dampers itself the stop pushes joint 4 alone."""
    fuzz = _fuzz_module()
    result = fuzz.run_case(fuzz.make_case(27, 3, 10_000, "dart-servo"), run_steps=4_000)
    assert result["faults"] == "offset:3@-23.2+imprecise:5@17.6:t=4.78+imprecise:6@26.2:t=1.5"
    assert result["arm_speed_ratio"] <= 1.05 and result["passed"], result


@pytest.mark.slow
@pytest.mark.parametrize(
    "index, faults",
    [
        (33, "frozen:2:t=10.54+frozen:6:t=10.53+frozen:7"),
        (14, "offset:1@34.5+offset:2@-43.7:t=17.3+frozen:5"),
    ],
)
def test_servo_goals_within_their_references_reach_keep_the_plan_and_the_margins(index, faults):
    """Fuzzer seed 3 on the servo plant, 10,000 steps. Case 33: the leading set-point's feedforward
    put each goal 0.4–0.65 rad beyond where the servo's own reference (moving at its speed register)
    got in a period, so the arm ran a motion the QP never planned, link 7 into the frame (38
    contacts). Case 14 (404 contacts) was a two-offset fit on a wrong branch putting link 5 into the
    hand; with goals within reach the arm moves otherwise and the fit keeps its branch (the fit
    itself is unchanged). Both pass."""
    result = _fuzz("--case", str(index), "--seed", "3", "--plant", "dart-servo", "--steps", "10000")[
        "results"
    ][0]
    assert result["faults"] == faults
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0 and result["passed"], result


def test_a_servo_wrist_accelerated_toward_the_frame_is_slowed_before_its_damper_speed():
    """Fuzzer seed 5 case 196 on the servo plant (one hidden offset), its first 2,100 steps: the
    QP let link 7 accelerate toward the frame up to its dampers' speed, which one period's rows
    allow, and the AX-12A could not reverse its torque in time (45 steps beyond its reach, link 7
    into the frame at step 2005). The rows' lookahead slows an approach the servo cannot stop."""
    fuzz = _fuzz_module()
    result = fuzz.run_case(fuzz.make_case(196, 5, 10_000, "dart-servo"), run_steps=2_100)
    assert result["faults"] == "offset:1@-38.9"
    assert result["self_contacts"] + result["table_contacts"] == 0, result


def test_a_pair_the_model_sees_separating_while_a_far_off_joint_closes_it_is_held_apart():
    """Fuzzer seed 5 case 124 on the torque plant, its first 4,000 steps: joint 3, imprecise and
    stale, planned at its interval's middle 0.35 rad from its link. The margin widened by |J_d|·u
    held where the pair might be, but the pair separated in the model while link 2 and link 7
    closed in the arm, and met at step 3,897. The margins' rows at the joint's interval ends see
    the approach."""
    fuzz = _fuzz_module()
    result = fuzz.run_case(fuzz.make_case(124, 5, 10_000, "dart"), run_steps=4_000)
    assert result["faults"] == "imprecise:3@21.4:t=18.1+offset:5@39.5+offset:7@-20.4:t=21.53"
    assert result["self_contacts"] + result["table_contacts"] == 0, result


def test_a_late_offset_survives_an_imprecise_neighbour_redrawing_every_few_periods():
    """Fuzzer seed 7 case 254 on the torque plant, its first 2,600 steps: joint 2's −15.5° offset
    came on at 6 s, found by its encoder jump; joints 6 and 7 redrew every 20 ms, and each redraw
    emptied the fit's window, so joint 2's offset rested on one frame at a time. At 11.2 s a
    one-frame refit explained the hand with joints 6 and 7 alone, and link 2 met the base at step
    2,494 (every step "ok"). The window is now kept through a redraw, re-expressed in the new offset."""
    fuzz = _fuzz_module()
    result = fuzz.run_case(fuzz.make_case(254, 7, 10_000, "dart"), run_steps=2_600)
    assert (
        result["faults"]
        == "offset:2@-15.5:t=6.05+imprecise:3@6.5:t=15+imprecise:6@12.2:t=7.78+imprecise:7@14.1"
    )
    assert result["self_contacts"] + result["table_contacts"] == 0, result


@pytest.mark.slow
@pytest.mark.parametrize(
    "index, faults",
    [
        (147, "frozen:1+offset:6@26.7+imprecise:7@18.2"),
        (225, "frozen:1:t=15.53+offset:2@-34.7:t=6.81+frozen:3:t=19.1+frozen:7:t=13.24"),
        (176, "imprecise:1@26.5:t=12.25+frozen:2+imprecise:4@26.2+offset:5@14.4:t=0.87"),
    ],
)
def test_servo_approaches_the_servos_cannot_stop_within_a_period_are_slowed_in_time(index, faults):
    """Fuzzer seed 5 on the servo plant, 10,000 steps: 29 and 163 contacts and joint 4 at 1.051×
    with margins one period long; they pass with the dampers' lookahead."""
    result = _fuzz("--case", str(index), "--seed", "5", "--plant", "dart-servo", "--steps", "10000")[
        "results"
    ][0]
    assert result["faults"] == faults
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0 and result["passed"], result
