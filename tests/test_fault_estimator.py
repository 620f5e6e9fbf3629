"""The fault estimator: what it believes from encoders, commands and camera frames alone."""

import math
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from bpm_control.controllers import FaultBelief, FaultEstimator, QPController
from bpm_control.estimation import Camera
from bpm_control.models import HOME, FaultSet
from bpm_control.models.faults import MAX_IMPRECISION_DEG
from bpm_control.sim import DartPlant


def wandering(arm, rng, steps, every=40, spread=0.25):
    targets, target = [], HOME.copy()
    for k in range(steps):
        if k % every == 0:
            target = np.clip(HOME + rng.normal(0.0, spread, arm.nq), arm.lower, arm.upper)
        targets.append(target)
    return targets


def drive(arm, spec, seconds, camera=None, seed=0, settled=False, watch=None):
    """Wandering targets under `spec` for `seconds`. `settled`: the plant steps once after the
    injection (as ReachEnv does), so the controller's first measurement already shows the faults;
    otherwise they appear at its second. `watch(m, controller)` is called each step."""
    plant = DartPlant(arm, with_object=False, seed=seed)
    m = plant.reset()
    plant.inject(FaultSet.parse(spec))
    if settled:
        m = plant.step()
    estimator = FaultEstimator(arm, plant.dt, camera=camera) if camera is not None else "default"
    controller = QPController(arm, dt=plant.dt, estimator=estimator)
    for target in wandering(arm, np.random.default_rng(seed), int(round(seconds / plant.dt))):
        r = controller.solve(m, target)
        plant.apply(r.command)
        m = plant.step()
        if watch is not None:
            watch(m, controller)
    return controller.belief, plant


@pytest.mark.parametrize("degrees", [45.0, 30.0])
@pytest.mark.parametrize("joint", range(1, 8))
def test_offset_found_within_a_second_of_motion(arm, joint, degrees):
    belief, _ = drive(arm, f"offset:{joint}@{degrees}", 1.0, seed=joint)
    i = joint - 1
    assert abs(math.degrees(belief.offset_rad[i]) - degrees) <= 2.0
    assert math.degrees(belief.offset_std_rad[i]) <= 2.0
    others = np.delete(np.abs(np.degrees(belief.offset_rad)), i)
    assert others.max() <= 2.0
    assert str(belief.faults()) == f"offset:{joint}@{math.degrees(belief.offset_rad[i]):g}"


@pytest.mark.parametrize("spec,joint", [("offset:2@-45", 2), ("offset:6@30", 6)])
def test_offset_found_through_a_noisy_camera(arm, spec, joint):
    camera = Camera(position_noise=0.002, orientation_noise=math.radians(0.5), seed=1)
    belief, _ = drive(arm, spec, 1.0, camera=camera)
    true = float(spec.split("@")[1])
    assert abs(math.degrees(belief.offset_rad[joint - 1]) - true) <= 2.0
    assert math.degrees(belief.offset_std_rad[joint - 1]) <= 2.0


@pytest.mark.parametrize("spec,seed", [("offset:1,2,4,5@45", 2), ("offset:2,3,4,6@45", 4)])
def test_four_offsets_give_no_redraws_and_no_link_past_its_stop(arm, spec, seed):
    """Four 45° offsets mis-predict gravity, so the links miss the plan every period: that is the
    links' own motion, not an imprecise redraw (each miss was once read as one and shifted the fit, and
    the wandering estimates looked like joints imprecise by 60–300°). No fit may put a link past its
    hard stop (the elbow-flipped branches that explain the hand as well), at any reading it was given:
    between frames too, as the arm moves on from the last frame and a fit pinned at a stop would
    carry the link beyond it."""
    worst, given = [-np.inf], [None]

    def past_stop(m, controller):
        if given[0] is not None:  # the belief was formed from the reading the controller was given
            links = given[0] + controller.belief.model_offset()
            worst[0] = max(worst[0], float(np.max(links - arm.upper)), float(np.max(arm.lower - links)))
        given[0] = m.q.copy()

    belief, _ = drive(arm, spec, 2.0, seed=seed, settled=True, watch=past_stop)
    assert worst[0] <= 0.02 + 1e-9  # the fit's slack past a stop
    assert belief.imprecision_rad.max() <= math.radians(MAX_IMPRECISION_DEG)


def test_two_offsets_at_once(arm):
    belief, _ = drive(arm, "offset:2@45+offset:6@-30", 1.0)
    assert np.degrees(belief.offset_rad) == pytest.approx([0, 45, 0, 0, 0, -30, 0], abs=2.0)


def test_a_fit_from_a_far_branch_never_explains_the_hand_worse(arm):
    """A window restart leaves one frame and a start on another branch (four 45° offsets, the fit
    holding four others): a full Gauss–Newton step overshot into a basin up to 40 cm off the hand,
    and the QP then planned the jaw into the table. Each fit must end no worse than it started."""
    from bpm_control.estimation.offset_fit import OffsetFit

    rng = np.random.default_rng(0)
    worse = []
    for case in range(200):
        fit = OffsetFit(arm)
        q = np.zeros(arm.nq)
        q[:7] = rng.uniform(0.5 * arm.lower[:7], 0.5 * arm.upper[:7])
        q_link = q.copy()
        q_link[rng.choice(7, 4, replace=False)] += np.radians(45.0) * rng.choice([-1.0, 1.0], 4)
        placement = arm.frame_placement(q_link)
        fit.samples = [(q, placement.translation.copy(), placement.rotation.copy())]
        fit._bounds = fit._physical_bounds()
        start = np.zeros(7)
        held = sorted(rng.choice(7, 4, replace=False).tolist())
        start[held] = rng.uniform(-1.5, 1.5, 4)
        r0, _ = fit._linearize(fit.samples, start)
        cost = fit._gauss_newton(held, start)[1]
        if cost > float(r0 @ r0) * (1 + 1e-9):
            worse.append((case, float(r0 @ r0), cost))
    assert not worse, worse


@pytest.mark.parametrize("joint", range(1, 8))
def test_frozen_flagged_within_50_ms_of_commanded_motion(arm, joint):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    plant.inject(FaultSet.parse(f"frozen:{joint}"))
    controller = QPController(arm, dt=plant.dt)
    target = HOME.copy()
    i = joint - 1
    target[i] = HOME[i] + (0.5 if HOME[i] + 0.5 <= arm.upper[i] else -0.5)
    asked = flagged = None
    for _k in range(100):
        r = controller.solve(m, target)
        if asked is None and abs(r.command.dq_des[i]) > 0:
            asked = m.t
        if flagged is None and controller.belief.frozen_probability[i] > 0.5:
            flagged = m.t
        plant.apply(r.command)
        m = plant.step()
    assert asked is not None and flagged is not None
    assert flagged - asked <= 0.05 + 1e-9
    assert controller.belief.locked[i]
    assert str(controller.belief.faults()) == f"frozen:{joint}"


def test_a_wrongly_suspected_joint_is_released_by_a_probe(arm):
    """A joint held against its target looks frozen; the probe's small motion clears it."""
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(arm, dt=plant.dt)
    estimator = controller.estimator
    estimator.frozen.log_odds[2] = estimator.frozen.bound  # suspicion planted, the joint is healthy
    estimator.frozen.locked[2] = True
    target = HOME.copy()
    target[2] += 0.3
    released_at = None
    for _k in range(int(1.5 / plant.dt)):
        r = controller.solve(m, target)
        if controller.belief.probing[2]:
            assert abs(r.command.dq_des[2]) <= 0.2 + 1e-9  # the probe is slow
        plant.apply(r.command)
        m = plant.step()
        if released_at is None and not controller.belief.locked[2]:
            released_at = m.t
    assert released_at is not None and released_at <= 1.0
    assert abs(m.q[2] - target[2]) < 0.02  # and then it tracks


def test_a_frozen_joint_stays_locked_through_its_probes(arm):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    plant.inject(FaultSet.parse("frozen:3"))
    controller = QPController(arm, dt=plant.dt)
    target = HOME.copy()
    target[2] += 0.3
    probes = 0
    for k in range(int(3.0 / plant.dt)):
        r = controller.solve(m, target)
        plant.apply(r.command)
        m = plant.step()
        if k > 20:
            assert controller.belief.locked[2]
            probes += bool(controller.belief.probing[2])
    assert probes > 0  # it was re-probed, and stayed locked


def test_belief_best_guess_and_planning_model():
    belief = FaultBelief()
    belief.offset_rad[3] = math.radians(30)
    belief.offset_std_rad[3] = 0.01
    belief.imprecision_rad[5] = math.radians(10)
    belief.stale[5] = True
    belief.offset_rad[5] = 0.1
    belief.frozen_probability[1] = 0.9
    assert str(belief.faults()) == "frozen:2+offset:4@30+imprecise:6@10"
    assert belief.model_offset() == pytest.approx([0, 0, 0, math.radians(30), 0, 0, 0, 0])
    assert belief.uncertainty() == pytest.approx([0, 0, 0, 0.03, 0, math.radians(10), 0, 0])


def test_a_stale_joint_plans_over_its_redraws_and_its_fitted_offset_alike():
    """Fuzzer seed 3 case 34 (torque plant): a 34.8° offset on joint 3 whose first fits wandered
    (5.5°, 12.7°, 5.7°, 0°) looked imprecise with a 21.5° bound. Moving, it went stale, and the plan
    put its link at the encoder angle with ±21.5°: 35° from the truth, which drove link 4 into link 2
    with every step "ok". A stale joint's interval now covers ±bound and the fitted offset alike."""
    belief = FaultBelief()
    belief.imprecision_rad[2] = math.radians(21.5)
    belief.offset_rad[2] = math.radians(35.0)
    belief.offset_std_rad[2] = math.radians(0.2)
    belief.stale[2] = True
    low = belief.model_offset()[2] - belief.uncertainty()[2]
    high = belief.model_offset()[2] + belief.uncertainty()[2]
    assert low <= math.radians(-21.5) and high >= math.radians(35.0 + 0.6)  # both, with 3σ of the fit
    assert high - low == pytest.approx(math.radians(35.0 + 21.5 + 2 * 0.6))  # and no wider


def _pi0_episodes(spec: str) -> tuple[str, int, int]:
    import torch

    from bpm_control.learning import ReachEnv, load_pretrained

    torch.set_num_threads(1)
    agent = load_pretrained()
    env = ReachEnv(faults=spec, seed=0)
    self_contacts = table_contacts = 0
    for episode in range(5):
        obs, _ = env.reset(seed=100 + episode)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            self_contacts += info["self_contacts"]
            table_contacts += info["table_contacts"]
            done = terminated or truncated
    return spec, self_contacts, table_contacts


def test_pi0_under_every_single_fault_touches_nothing():
    specs = [f"{mode}:{j}" for mode in ("frozen", "offset", "imprecise") for j in range(1, 8)]
    with ProcessPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(_pi0_episodes, specs))
    touched = [(spec, s, t) for spec, s, t in results if s or t]
    assert not touched, f"contacts (fault, self, table): {touched}"


def test_a_bus_period_that_is_not_exactly_dt_is_no_encoder_jump(arm):
    """A real bus period jitters: encoder steps are compared with the motion over the time that
    passed, not over the nominal dt (read as jumps, they made a healthy arm "imprecise")."""
    from bpm_control.models import Command, Measurement

    estimator = FaultEstimator(arm, dt=0.01, actuation="servo")
    rng = np.random.default_rng(0)
    speed = np.r_[np.full(7, 1.5), 0.0]  # every joint moving at 1.5 rad/s, a finite-difference reading
    q, t = HOME.copy(), 0.0
    command = Command(q_des=q, dq_des=speed)
    for _ in range(300):
        period = 0.01 + rng.uniform(-0.003, 0.003)
        t, q = t + period, q + speed * period
        belief = estimator.update(Measurement(t=t, q=q.copy(), dq=speed.copy()), command)
    assert not belief.imprecision_rad.any(), np.degrees(belief.imprecision_rad)
    assert np.abs(belief.offset_rad).max() < 1e-9


def test_the_estimator_logs_what_it_comes_to_believe(arm, caplog):
    """At DEBUG the estimator says when a joint is believed frozen and which joints carry offsets."""
    import logging

    with caplog.at_level(logging.DEBUG, logger="bpm_control.estimation.fault_estimator"):
        drive(arm, "frozen:2+offset:5@30", 1.0)
    lines = [r.getMessage() for r in caplog.records]
    assert any("joints believed frozen [2]" in line for line in lines), lines
    assert any("offsets fitted on joints" in line and "(5, " in line for line in lines), lines
    with caplog.at_level(logging.INFO, logger="bpm_control.estimation.fault_estimator"):
        caplog.clear()
        drive(arm, "frozen:2", 0.2)
    assert not caplog.records  # nothing below DEBUG


@pytest.mark.parametrize("at_stop, believed_from_stop_deg", [(True, 1.0), (True, 7.0), (False, None)])
def test_a_link_pressed_on_its_stop_is_no_frozen_joint(arm, at_stop, believed_from_stop_deg):
    """A joint commanded into the hard stop its believed link is at stalls, frozen or free: no
    freeze is inferred from it (fuzz case 159 locked an offset joint so, dropped its −38.9° and
    drove the arm on a wrong fit). "At" allows for a fit that is off: among imprecise joints one was
    7° off with a 1° std (case 228). Pushed the same way mid-range, the stall still locks it."""
    from bpm_control.models import Command, Measurement

    estimator = FaultEstimator(arm, dt=0.005)
    i, offset = 3, math.radians(-38.0)
    q = HOME.copy()
    q[i] = arm.lower[i] - offset + math.radians(believed_from_stop_deg) if at_stop else 0.0
    estimator.fit.delta[i] = offset
    push = np.zeros(arm.nq)
    push[i] = -1.0
    command = Command(q_des=q, dq_des=push)
    for k in range(1, 41):
        measured = Measurement(t=k * 0.005, q=q.copy(), dq=np.zeros(arm.nq))
        belief = estimator.update(measured, command, frame=None)
    assert bool(belief.locked[i]) == (not at_stop), belief.frozen_probability[i]


@pytest.mark.parametrize("offset_deg", [-30.0, None])
def test_a_stall_on_a_stop_an_unseen_offset_explains_is_no_freeze(arm, offset_deg):
    """A joint that stalls where a hard stop would stop it, with frames the fit has not yet explained
    by its offset (it sat on its stop, moving the hand little; fuzz seed 0 case 7 locked it so and
    the fit, leaving locked joints out, never found it): the offset stop − encoder is tried on the
    window's frames and taken when they say so. A frozen joint (no offset: the frames show the link
    where the encoder is) is still locked."""
    from bpm_control.models import Command, Measurement

    estimator = FaultEstimator(arm, dt=0.005)
    i = 3
    offset = 0.0 if offset_deg is None else math.radians(offset_deg)
    q = HOME.copy()
    q[i] = arm.lower[i] - math.radians(-30.0)  # where the encoder reads if the link is on its stop
    rng = np.random.default_rng(0)
    for _ in range(6):  # the window: the other joints a little apart, the link where the fault puts it
        qk = q + np.r_[rng.normal(0.0, 0.05, 7), 0.0]
        qk[i] = q[i]
        link = qk.copy()
        link[i] += offset
        placement = arm.frame_placement(link)
        estimator.fit.samples.append((qk, placement.translation.copy(), placement.rotation.copy()))
    push = np.zeros(arm.nq)
    push[i] = -1.0
    command = Command(q_des=q, dq_des=push)
    for k in range(1, 41):
        belief = estimator.update(
            Measurement(t=k * 0.005, q=q.copy(), dq=np.zeros(arm.nq)), command, frame=None
        )
    if offset_deg is None:
        assert belief.locked[i]
    else:
        assert not belief.locked[i], belief.frozen_probability[i]
        assert math.degrees(belief.offset_rad[i]) == pytest.approx(offset_deg, abs=1.0)


def _pose_frame(arm, link, t=0.0):
    """The noise-free camera frame of the hand with the links at `link`."""
    from bpm_control.estimation.camera import PoseFrame
    from bpm_control.models.rotations import quaternion_xyzw

    placement = arm.frame_placement(link)
    rotation = placement.rotation.copy()
    return PoseFrame(t, placement.translation.copy(), rotation, quaternion_xyzw(rotation))


@pytest.mark.parametrize("felt", [True, False])
def test_a_link_felt_on_its_stop_pins_its_offset_among_imprecise_neighbours(arm, felt):
    """Fuzz seed 0 case 205 (offset:4@-38.5 among imprecise joints 1 and 6): joint 4's link on its
    stop, the fit 7° off with a 0.5° std, joint 1's error taking up the difference — the hand alone
    cannot tell (`felt=False` shows it). The arm drove the link it believed 8° clear into its stop at
    1.5 rad/s again and again and the jaw reached 2.7× its speed. Felt on its stop, the joint's
    offset is stop − encoder: the fit takes it and finds joint 6's error beside it."""
    from bpm_control.estimation.offset_fit import LIMIT_SLACK, OffsetFit

    truth = np.radians([9.5, 0, 0, -38.5, 0, 8.0, 0])
    fit = OffsetFit(arm, 2e-3, math.radians(1.0))
    fit.delta, fit.active = np.radians([8.2, 0, 0, -30.7, 0, 0, 0]), [0, 3]  # where case 205's fit was
    if felt:
        fit.feel_stop(3, float(truth[3]))
    excluded = np.array([0, 0, 0, 0, 0, 0, 1], dtype=bool)  # joint 7 locked (frozen)
    for k, moved in enumerate((0.0, 0.05)):
        link = np.array([0.41 + moved, -0.82, 2.44 - moved, arm.lower[3], -0.31, -0.25 + moved, -1.3, 0.0])
        q = link.copy()
        q[:7] -= truth
        fit.update(q, _pose_frame(arm, link, 0.033 * k), excluded)
    error = np.degrees(np.abs(fit.delta - truth))
    if felt:
        assert error[3] <= math.degrees(LIMIT_SLACK) and error[5] < 1.0 and error[0] < 1.0, error
        assert fit.std[3] <= LIMIT_SLACK  # known from the stop, not from the hand
    else:
        assert error[3] > 5.0 and fit.std[3] < math.radians(1.0), error  # confidently wrong


def test_a_felt_stop_the_frames_contradict_is_let_go(arm):
    """A stall that was not the stop (the link held by something else) must not bend the fit: the
    frames of a healthy arm explain the hand with no offset, so a felt 20° is dropped."""
    from bpm_control.estimation.offset_fit import OffsetFit

    fit = OffsetFit(arm, 2e-3, math.radians(1.0))
    fit.feel_stop(3, math.radians(-20.0))
    link = np.array([0.41, -0.82, 2.44, -1.2, -0.31, -0.25, -1.3, 0.0])
    fit.update(link.copy(), _pose_frame(arm, link), np.zeros(7, dtype=bool))
    assert not np.isfinite(fit.felt[0]).any()
    assert np.abs(np.degrees(fit.delta)).max() < 0.5, np.degrees(fit.delta)


def test_a_free_joint_stalled_into_its_stop_is_felt_there_not_locked(arm):
    """Pushed into the stop its believed link is near, a joint that does not move reports the stall
    as its link on that stop (−1: the lower one) and gathers no freeze evidence."""
    from bpm_control.estimation.frozen_evidence import FrozenEvidence

    evidence = FrozenEvidence(7, 0.005)
    at_lower = np.zeros(7, dtype=bool)
    at_lower[2] = True
    asked = np.zeros(7)
    asked[2] = -1.0
    q = np.zeros(7)
    reported = []
    for _ in range(20):
        evidence.observe(q, np.zeros(7), asked, asked * 0.005, at_stop=(at_lower, np.zeros(7, dtype=bool)))
        reported.append(evidence.stalled_into_stop.copy())
    assert all(r[2] == -1 for r in reported[1:]) and not any(r[[0, 1, 3, 4, 5, 6]].any() for r in reported)
    assert not evidence.locked.any()


def test_a_fit_that_cannot_explain_its_window_is_tried_from_other_starts(arm):
    """Fuzz seed 0 case 20: after a window restart, Gauss–Newton from the last estimate ended on a
    far branch (joint 4 at 124°, joint 6 at −155°) that explained the frame worse than the truth by
    80; the arm drove on it, a link met its stop and the jaw reached 1.2× its speed. A fit above the
    change threshold is tried again from the last estimate that explained its window and from no
    offsets, and the best is kept."""
    from bpm_control.estimation.offset_fit import OffsetFit

    truth = np.radians([-6.4, 0, -16.9, -28.3, 0, 0, -17.6])
    link = np.array([1.3, 1.8, -0.8, -1.8, 0.1, 2.6, -0.2, 0.0])
    q = link.copy()
    q[:7] -= truth
    fit = OffsetFit(arm, 2e-3, math.radians(1.0))
    fit.delta, fit.active = np.radians([0, 0, -11.0, 124.5, -37.4, -154.7, 0]), [2, 3, 4, 5]  # case 20's
    fit.update(q, _pose_frame(arm, link), np.zeros(7, dtype=bool))
    assert np.abs(np.degrees(fit.delta - truth)).max() < 0.5, np.degrees(fit.delta)
    assert fit.cost < 1.0


def test_a_stop_hypothesis_is_tried_afresh_when_a_wrong_fit_leaves_no_room(arm):
    """Fuzz seed 0 case 30: joint 6's −42.4° was lost in fast motion and four wrong offsets explained
    one frame (cost 150; the truth's 6). Joint 6 stalled on its stop, but its offset could not be
    tried: the fit held its four joints already. The hypothesis is now also fitted afresh, the
    other joints chosen by the tests, and taken."""
    from bpm_control.estimation.offset_fit import OffsetFit

    truth = np.radians([7.8, 0, 0, 0.2, 0, -42.4, 0])
    link = np.array([-0.58, 1.74, -0.19, -0.62, 0.65, arm.lower[5], -1.32, 0.0])
    q = link.copy()
    q[:7] -= truth
    fit = OffsetFit(arm, 2e-3, math.radians(1.0))
    frame = _pose_frame(arm, link)
    fit.samples = [(q, frame.position, frame.rotation)]  # the window: the frame the wrong fit explains
    fit.delta, fit.active = np.radians([11.7, 4.9, 0, -44.6, 0, 0, -16.0]), [0, 1, 3, 6]  # case 30's
    assert fit.try_offset(5, float(arm.lower[5] - q[5]), np.zeros(7, dtype=bool))
    assert (
        abs(math.degrees(fit.delta[5] - truth[5])) < 0.5 and abs(math.degrees(fit.delta[0] - truth[0])) < 1.0
    )


class _Forgetful(dict):
    """A linearisation store that never returns what it holds: every frame recomputed."""

    def get(self, key, default=None):
        return default


def test_the_kept_linearisations_are_the_numbers_a_refit_would_compute(arm):
    """The fit keeps each frame's linearisation at the offsets it was taken at and reuses it; over a
    sequence of noisy frames under three offsets, with windows restarting, its estimates are the
    recomputed ones bit for bit."""
    from bpm_control.estimation.offset_fit import OffsetFit

    rng = np.random.default_rng(3)
    truth = np.radians([0, 25, 0, -30, 0, 15, 0])
    kept, recomputed = OffsetFit(arm, 2e-3, math.radians(1.0)), OffsetFit(arm, 2e-3, math.radians(1.0))
    recomputed._linearized = _Forgetful()
    excluded = np.zeros(7, dtype=bool)
    link = HOME.copy()
    reused = 0
    for k in range(40):
        link[:7] += rng.normal(0.0, 0.03, 7)
        if k == 20:
            truth[2] = math.radians(12)  # the fault changes: a new window
        frame = _pose_frame(arm, link, 0.033 * k)
        frame.position[:] += rng.normal(0.0, 2e-3, 3)
        q = link.copy()
        q[:7] -= truth
        before = len(kept._linearized)
        kept.update(q, frame, excluded)
        recomputed.update(q, frame, excluded)
        reused += len(kept.samples) - (len(kept._linearized) - before)
        for name in ("delta", "std", "dense_std"):
            assert np.array_equal(getattr(kept, name), getattr(recomputed, name)), (k, name)
        assert kept.cost == recomputed.cost and kept.active == recomputed.active
    assert reused > 100  # the store was used, not only filled


def test_an_encoder_jump_keeps_the_window_in_the_new_offset(arm):
    """An imprecise joint's redraw (an encoder step its link did not make) shifts its offset; the
    window's frames stay, each re-expressed so that its links q + δ are what they were: the other
    joints' evidence survives a neighbour that redraws every few periods."""
    from bpm_control.estimation.offset_fit import OffsetFit

    truth = np.radians([0, -15.5, 0, 0, 0, 0, 8.0])
    fit = OffsetFit(arm, 2e-3, math.radians(1.0))
    for k in range(8):
        link = np.array([0.3, -0.6 + 0.04 * k, 1.9, -1.1, 0.2 - 0.03 * k, -0.4, 0.5, 0.0])
        q = link.copy()
        q[:7] -= truth
        fit.update(q, _pose_frame(arm, link, 0.033 * k), np.zeros(7, dtype=bool))
    links_before = [s[0][:7] + fit.delta for s in fit.samples]
    fit.shift(6, math.radians(-12.0))
    assert len(fit.samples) == 8
    for s, before in zip(fit.samples, links_before, strict=True):
        assert np.allclose(s[0][:7] + fit.delta, before, atol=1e-12)
    assert abs(math.degrees(fit.delta[1]) + 15.5) < 0.5
