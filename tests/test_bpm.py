"""BPM's pieces on constructed ensembles, the prior library, and the oracle."""

import math

import numpy as np
import pytest
import torch
from point_mass import PointMassReach

from bpm_control.learning.baselines.finetune import LibraryFinetune
from bpm_control.learning.bpm.belief import MemberBelief
from bpm_control.learning.bpm.bpm import BPM
from bpm_control.learning.bpm.config import BPMConfig
from bpm_control.learning.bpm.ensemble import BehaviourEnsemble, MemberInfo
from bpm_control.learning.bpm.library import PriorEntry, PriorLibrary, prior_name, single_joint_faults
from bpm_control.learning.bpm.selection import member_posterior, select_prior
from bpm_control.learning.bpm.value_improvement import value_improvement_probability
from bpm_control.learning.common.replay_buffer import Batch
from bpm_control.learning.ddpg.ddpg import DDPG, DDPGConfig
from bpm_control.models import FaultSet

OBS, ACT = 4, 2
GAMMA = 0.98


def paper(**settings) -> BPMConfig:
    """Algorithm 1's candidates, the ensemble and the learner: the model candidate needs a ReachEnv's
    QP controller, which the constructed ensembles and the point mass here do not have."""
    return BPMConfig(model_proposes=False, **settings)


def make_prior(seed: int = 0, critic_value: float | None = None, action: list[float] | None = None) -> DDPG:
    """A small DDPG; with `critic_value` its critic is the constant Q ≡ value, with `action` its actor
    always outputs tanh⁻¹-free `action` (last layer zeroed, bias = atanh(action))."""
    agent = DDPG(OBS, ACT, DDPGConfig(hidden=(16, 16), ensemble_size=0, gamma=GAMMA), seed=seed)
    with torch.no_grad():
        if critic_value is not None:
            for net in (agent.critic, agent.critic_target):
                net.net[-1].weight.zero_()
                net.net[-1].bias.fill_(critic_value)
        if action is not None:
            for net in (agent.actor, agent.actor_target):
                net.net[-1].weight.zero_()
                net.net[-1].bias.copy_(torch.atanh(torch.tensor(action)))
    return agent


def transitions(n: int, reward: float, terminated: bool = False, seed: int = 0) -> list[tuple]:
    rng = np.random.default_rng(seed)
    return [
        (
            rng.uniform(-1, 1, OBS).astype(np.float32),
            rng.uniform(-1, 1, ACT).astype(np.float32),
            reward,
            rng.uniform(-1, 1, OBS).astype(np.float32),
            terminated,
        )
        for _ in range(n)
    ]


def test_rho_equals_its_closed_form_on_constructed_critics():
    """Proposer's critic ≡ −1 with σ 0.3, learner's ≡ −1.5 with σ 0.4: ρ = Φ(0.5 / 0.5) = Φ(1)."""
    bpm = BPM(
        make_prior(critic_value=-1.5),
        BPMConfig(kappa=0.5),
        seed=0,
        library=[make_prior(1, critic_value=-1.0)],
    )
    bpm.proposer, bpm.member_sigma, bpm.learner_sigma = 1, np.array([0.2, 0.3]), 0.4
    _, accepted, rho = bpm.decide(np.zeros(OBS, np.float32))
    phi_1 = 0.5 * (1 + math.erf(1 / math.sqrt(2)))
    assert rho == pytest.approx(phi_1, abs=1e-5) and accepted
    draws = np.random.default_rng(0).standard_normal((2, 200_000))
    assert np.mean(-1.0 + 0.3 * draws[0] > -1.5 + 0.4 * draws[1]) == pytest.approx(rho, abs=0.005)
    bpm.proposer = 0  # π0's critic against the learner's own (the same network): ρ = 1/2, not > κ
    _, accepted, rho = bpm.decide(np.zeros(OBS, np.float32))
    assert rho == pytest.approx(0.5) and not accepted
    with pytest.raises(ValueError, match="learner_sigma"):
        value_improvement_probability(0.0, 0.0, 1.0, 0.0)


def test_rho_with_the_learners_critic_values_both_actions_with_it():
    """rho_critic="learner": Q_θ(s, a) = −‖a − (0.5, 0)‖², σ_θ 0.4, proposal (0.5, 0), π_θ(s) = 0:
    ρ = Φ(0.25 / (√2·0.4)); the proposer's own critic (≡ −100) is not asked."""
    bpm = BPM(
        make_prior(action=[0.0, 0.0]),
        BPMConfig(rho_critic="learner"),
        seed=0,
        library=[make_prior(1, critic_value=-100.0, action=[0.5, 0.0])],
    )
    bpm.learner.critic = lambda s, a: -((a - torch.tensor([0.5, 0.0])) ** 2).sum(-1, keepdim=True)
    bpm.proposer, bpm.member_sigma, bpm.learner_sigma = 1, np.array([0.2, 0.3]), 0.4
    action, accepted, rho = bpm.decide(np.zeros(OBS, np.float32))
    z = 0.25 / (math.sqrt(2) * 0.4)
    assert rho == pytest.approx(0.5 * (1 + math.erf(z / math.sqrt(2))), abs=1e-5)
    assert accepted and np.allclose(action, [0.5, 0.0], atol=1e-6)
    bpm.config.rho_critic = "member"  # Algorithm 1's ρ: the proposer's critic (−100) loses
    assert not bpm.decide(np.zeros(OBS, np.float32))[1]


def test_member_critic_learns_the_returns_of_a_changed_arm():
    """Terminal transitions with r = −1 − 0.5·s_0: the member's critic (prior ≡ −0.1) moves to them."""
    prior = make_prior(critic_value=-0.1)
    ensemble = BehaviourEnsemble(
        [prior, make_prior(3, critic_value=-0.1)],
        [MemberInfo("pi0", "none"), MemberInfo("b", "x")],
        GAMMA,
        critic_lr=3e-3,
    )
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (512, OBS)).astype(np.float32)
    act = rng.uniform(-1, 1, (512, ACT)).astype(np.float32)
    rew = (-1 - 0.5 * obs[:, :1]).astype(np.float32)
    batch = tuple(torch.from_numpy(x) for x in (obs, act, rew, obs, np.ones((512, 1), np.float32)))
    before = float((ensemble.values(batch[0], batch[1]) - batch[2][:, 0]).pow(2).mean())
    for _ in range(400):
        idx = rng.integers(0, 512, 64)
        ensemble.update(tuple(x[idx] for x in batch))
    after = float((ensemble.values(batch[0], batch[1]) - batch[2][:, 0]).pow(2).mean())
    assert after < 0.1 * before
    assert ensemble.actors.weights[0].requires_grad is False  # member actors stay fixed


def test_beta_concentrates_on_the_member_whose_critic_predicts_td_targets():
    """r = −0.02 each step: a constant critic −1 has residual r − (1−γ)·(−1) = 0; −3 does not."""
    bpm = BPM(make_prior(critic_value=-3.0), paper(), seed=0, library=[make_prior(1, critic_value=-1.0)])
    for episode in range(10):
        bpm.fold_evidence(transitions(50, -0.02, seed=episode))
    assert bpm.beta[1] > 0.95
    assert bpm.belief.sigma > 0


def test_beta_does_not_collapse_on_one_outlier_episode():
    belief = MemberBelief(2, floor=0.05, n_ref=50)
    rng = np.random.default_rng(0)
    for _ in range(4):  # member 0 explains the arm
        belief.update(np.stack([0.05 * rng.standard_normal(50), 0.3 * rng.standard_normal(50)]))
    good = belief.beta[0]
    belief.update(
        np.stack([np.full(50, 100.0), 0.3 * rng.standard_normal(50)])
    )  # one wild episode for member 0
    assert belief.beta.min() >= 0.05 / 2 - 1e-12 and math.isclose(belief.beta.sum(), 1.0)
    assert belief.beta[0] > 0.5, (good, belief.beta)  # bounded evidence: one episode does not undo four


def test_per_step_and_per_episode_beta_see_the_same_evidence():
    rng = np.random.default_rng(1)
    residuals = np.stack([0.05 * rng.standard_normal(50), 0.2 * rng.standard_normal(50)])
    per_episode, per_step = MemberBelief(2, n_ref=50), MemberBelief(2, n_ref=50)
    per_episode.sigma2 = per_step.sigma2 = 0.01
    per_episode.sigma_decay = per_step.sigma_decay = 0.999999  # hold σ: only the schedule differs
    per_episode.update(residuals)
    for t in range(50):
        per_step.update(residuals[:, t : t + 1])
    assert per_step.beta[0] > 0.7 and per_episode.beta[0] > 0.7
    assert per_step.beta[0] == pytest.approx(per_episode.beta[0], abs=0.05)


@pytest.mark.parametrize(
    "rejected_value, weight", [("fixed_critic", 0.5), ("fixed_critic", 0.2), ("unused", 0.5)]
)
def test_rejected_states_bootstrap_from_q0_with_the_configured_weight(rejected_value, weight):
    bpm = BPM(
        make_prior(critic_value=-2.0),
        BPMConfig(rejected_value=rejected_value, fixed_critic_weight=weight),
        seed=0,
    )
    with torch.no_grad():  # the learner's critic moved away from Q0 (≡ −2) to ≡ −1
        bpm.learner.critic_target.net[-1].bias.fill_(-1.0)
    obs = torch.zeros(4, OBS)
    flags = torch.tensor([[1.0], [0.0], [1.0], [0.0]])  # accepted, rejected, ...
    batch = Batch(obs, torch.zeros(4, ACT), torch.zeros(4, 1), obs, torch.zeros(4, 1), flags)
    with torch.no_grad():  # as in DDPG.update
        s2 = bpm.learner.normalizer(obs)
        next_value = bpm.learner.critic_target(s2, bpm.learner.actor_target(s2))
        out = bpm._bootstrap(next_value, s2, batch)[:, 0]
    w = weight if rejected_value == "fixed_critic" else 0.0
    np.testing.assert_allclose(out.numpy(), [-1.0, -1.0 - w, -1.0, -1.0 - w], atol=1e-6)
    bpm.episodes = [{}] * 5  # after one half-life the weight has halved
    assert bpm.fixed_critic_weight() == pytest.approx(w / 2)


def test_leave_one_out_excludes_exactly_the_matching_prior(tmp_path):
    library = PriorLibrary(tmp_path)
    for spec in single_joint_faults(["frozen", "offset"], [2, 3]) + ["offset:2@30+offset:3@45"]:
        library.entries[prior_name(spec)] = PriorEntry(
            prior_name(spec), spec, "pretrained", 10, 0, "0" * 64, 1.0
        )
    kept = [e.faults for e in library.select(FaultSet.parse("offset:3@20"))]
    assert "offset:3@45" not in kept and len(kept) == 4  # the same (mode, joint), whatever the magnitude
    assert {"frozen:3", "offset:2@45", "frozen:2", "offset:2@30+offset:3@45"} == set(kept)
    kept = [e.faults for e in library.select(FaultSet.parse("offset:3@45+offset:2@45"))]
    assert "offset:2@30+offset:3@45" not in kept and len(kept) == 4
    assert len(library.select(None)) == 5


def test_library_finetune_selects_the_prior_bpm_selects_on_the_same_evidence():
    """Three priors whose critics ≡ −3, −1, −2: on r = −0.02 evidence, the −1 one explains the arm."""
    main, lib = (
        make_prior(critic_value=-3.0),
        [make_prior(1, critic_value=-1.0), make_prior(2, critic_value=-2.0)],
    )
    infos = [MemberInfo("a", "frozen:1"), MemberInfo("b", "frozen:2")]
    evidence = transitions(50, -0.02)
    bpm = BPM(
        main, paper(restart_from_prior=True, learner_proposes=False), seed=0, library=lib, library_infos=infos
    )
    bpm.fold_evidence(evidence)
    bpm._maybe_switch_prior()
    finetune = LibraryFinetune(main, lib, infos, paper(), seed=0)
    beta = member_posterior(finetune.ensemble, [evidence], paper(), 50)
    np.testing.assert_allclose(beta, bpm.beta)
    assert select_prior(beta, BPMConfig().select_threshold) == bpm.learner_prior == 1
    obs = np.full(OBS, 0.3, np.float32)
    np.testing.assert_allclose(bpm.act(obs), lib[0].act(obs))  # the learner restarted from it
    default = BPM(main, paper(), seed=0, library=lib, library_infos=infos)
    default.fold_evidence(evidence)
    default._maybe_switch_prior()
    assert default.learner_prior == 0  # by default the learner stays π0's (measured: see BPMConfig)
    np.testing.assert_allclose(default.act(obs), main.act(obs))


def test_filter_accepts_better_and_rejects_worse_proposals_and_nofilter_accepts_all():
    better = BPM(
        make_prior(critic_value=-2.0, action=[0.0, 0.0]),
        BPMConfig(),
        seed=0,
        library=[make_prior(1, critic_value=-0.5, action=[0.8, 0.0])],
    )
    better.proposer = 1
    action, accepted, _ = better.decide(np.zeros(OBS, np.float32))
    assert accepted and np.allclose(action, [0.8, 0.0], atol=1e-6)
    worse = BPM(
        make_prior(critic_value=-0.5, action=[0.0, 0.0]),
        BPMConfig(),
        seed=0,
        library=[make_prior(1, critic_value=-2.0, action=[0.8, 0.0])],
    )
    worse.proposer = 1
    action, accepted, _ = worse.decide(np.zeros(OBS, np.float32))
    assert not accepted and np.allclose(action, [0.0, 0.0], atol=1e-6)
    worse.config.filter = False
    assert worse.decide(np.zeros(OBS, np.float32))[1]


def test_bias_term_is_scaled_to_q_and_only_on_accepted_states():
    """The target is Σ β_k π_k(s) over the candidates, the learner's own share pointing at π_θ(s)."""
    bpm = BPM(
        make_prior(critic_value=-2.0),
        paper(bias_weight=0.1),
        seed=0,
        library=[make_prior(1, action=[0.5, -0.5])],
    )
    bpm.belief.log_posterior = np.log(np.array([0.001, 0.699, 0.3]))  # π0, the prior, the learner
    obs = torch.zeros(4, OBS)
    s, pi = bpm.learner.normalizer(obs), torch.full((4, ACT), 0.2)
    none = Batch(obs, None, None, None, None, torch.zeros(4, 1))
    assert float(bpm.bias_term(s, pi, none)) == 0.0
    every = Batch(obs, None, None, None, None, torch.ones(4, 1))
    actions = [bpm.ensemble.actions(obs)[k, 0].numpy() for k in range(2)] + [pi[0].numpy()]
    target = bpm.beta @ np.array(actions)
    with torch.no_grad():
        scale = float(bpm.learner.critic(s, pi).abs().mean())
    expected = 0.1 * bpm.belief.confidence * scale * float(((pi[0].numpy() - target) ** 2).sum())
    assert expected > 0 and float(bpm.bias_term(s, pi, every)) == pytest.approx(expected, rel=1e-4)


def test_thompson_frequencies_match_beta():
    belief = MemberBelief(4)
    belief.log_posterior = np.log(np.array([0.1, 0.2, 0.3, 0.4]))
    rng = np.random.default_rng(0)
    n = 4000
    counts = np.bincount([belief.sample(rng) for _ in range(n)], minlength=4)
    expected = n * belief.beta
    assert ((counts - expected) ** 2 / expected).sum() < 16.27  # χ²(3) at p = 0.001


@pytest.mark.parametrize("schedule", ["episode", "step"])
def test_same_seed_same_learning_curve(schedule):
    def curve(seed):
        prior = make_prior()
        prior.config.batch_size = 16
        bpm = BPM(
            prior,
            paper(learning_starts=20, beta_update=schedule, thompson=schedule),
            seed=seed,
            library=[make_prior(1)],
            episode_steps=10,
        )
        bpm.learner.config.batch_size = 16
        return [(e["return"], e["beta"]) for e in bpm.learn(PointMassReach(horizon=10), 5, progress=False)]

    assert curve(3) == curve(3)
    assert curve(3) != curve(4)


def test_bpm_saves_and_loads_its_adaptation(tmp_path):
    main, lib = make_prior(), [make_prior(1)]
    bpm = BPM(main, paper(learning_starts=5), seed=0, library=lib, episode_steps=10)
    bpm.learner.config.batch_size = 8
    bpm.learn(PointMassReach(horizon=10), 2, progress=False)
    bpm.save(tmp_path / "bpm.pt")
    again = BPM.load(tmp_path / "bpm.pt", main, library=lib)
    obs = np.full(OBS, 0.3, np.float32)
    np.testing.assert_allclose(again.act(obs), bpm.act(obs))
    np.testing.assert_allclose(again.beta, bpm.beta)
    with pytest.raises(ValueError, match="was made with members"):
        BPM.load(tmp_path / "bpm.pt", main, library=lib, library_infos=[MemberInfo("other", "frozen:1")])


def test_bad_bpm_settings_are_refused_by_name():
    with pytest.raises(ValueError, match="beta_update='weekly'"):
        BPMConfig(beta_update="weekly")
    with pytest.raises(ValueError, match="fixed_critic_weight"):
        BPMConfig(fixed_critic_weight=2.0)


def test_oracle_ik_and_execution_with_a_frozen_joint(arm):
    from bpm_control.controllers.ik import FaultAwareIK
    from bpm_control.learning import ReachEnv
    from bpm_control.learning.baselines.oracle import Oracle, TrueFaultModel
    from bpm_control.sim import HOME, FaultSet

    target = np.array([0.27, 0.05, 0.05])
    faults = FaultSet.parse("frozen:4")
    ik = FaultAwareIK(arm)
    q, err = ik.solve(target, faults, HOME)
    assert err <= 1e-3 and q[3] == pytest.approx(HOME[3])
    env = ReachEnv(faults=faults, fault_model=TrueFaultModel)
    obs, info = env.reset(seed=0, options={"target": target})
    oracle = Oracle(env)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(oracle(obs))
        done = terminated or truncated
    assert info["position_error_m"] <= 0.02


@pytest.mark.parametrize("spec", ["offset:3@45", "imprecise:2@10"])
def test_oracle_plans_with_the_true_fault_model_and_reaches(spec):
    """Told the faults, the oracle's QP plans with the true offsets and draws: an upper bound again."""
    from bpm_control.learning import ReachEnv, evaluate
    from bpm_control.learning.baselines.oracle import Oracle, TrueFaultModel

    env = ReachEnv(faults=spec, fault_model=TrueFaultModel)
    oracle = Oracle(env)
    assert isinstance(env.controller.estimator, TrueFaultModel)
    with pytest.raises(ValueError, match="fault_model=TrueFaultModel"):
        Oracle(ReachEnv(faults=spec))  # an env whose safety layer estimates cannot host the oracle
    result = evaluate(oracle, env, 6, seed=3)
    assert result["success_rate"] >= 5 / 6
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0
    told = env.controller.estimator.update(None, None)
    assert told.offset_rad == pytest.approx(env.plant.hidden_offset[:7], abs=1e-12)


def test_oracle_goal_poses_clear_the_qp_margin_where_the_nearest_ik_pose_does_not():
    """frozen:7, seed 3: the IK pose nearest the start sits 0.3–0.8 cm from a link or the table, inside
    the QP's 1 cm margin, so the arm stopped short (3 of 10 within 2 cm); the oracle's goal pose
    clears the margin and the hand arrives."""
    from bpm_control.learning import ReachEnv, evaluate
    from bpm_control.learning.baselines.oracle import Oracle, TrueFaultModel
    from bpm_control.learning.tasks.success import SUCCESS_POSITION_M

    env = ReachEnv(faults="frozen:7", fault_model=TrueFaultModel)
    oracle = Oracle(env)
    plan, poses = oracle.goal_pose, []
    oracle.goal_pose = lambda *a: poses.append(plan(*a)) or poses[-1]
    result = evaluate(oracle, env, 10, seed=3)
    gaps = [env.arm.collision_distances(q).min() for q in poses]
    assert min(gaps) >= env.controller.config.margin
    assert result["success_rate"] >= 0.9 and result["median_position_error_m"] < SUCCESS_POSITION_M
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0


@pytest.mark.parametrize(
    "damage, message",
    [("drop:belief", "lacks the field 'belief'"), ("config:wobble", "unknown config field 'wobble'")],
)
def test_a_damaged_bpm_checkpoint_names_the_field(tmp_path, damage, message):
    from bpm_control.learning.common.checkpoint import load_checkpoint, save_atomic

    prior = make_prior()
    BPM(prior, seed=0).save(tmp_path / "bpm.pt")
    state = load_checkpoint(tmp_path / "bpm.pt", "bpm_control.bpm")
    kind, name = damage.split(":")
    if kind == "drop":
        del state[name]
    else:
        state["config"][name] = 1
    save_atomic(state, tmp_path / "bpm.pt")
    with pytest.raises(ValueError, match=message):
        BPM.load(tmp_path / "bpm.pt", prior)


def test_tilt_bounded_ik_keeps_the_approach_axis_near_straight_down(arm):
    from bpm_control.controllers.ik import FaultAwareIK
    from bpm_control.sim import HOME, FaultSet

    target = np.array([0.27, 0.05, 0.10])
    ik = FaultAwareIK(arm, max_tilt_deg=10.0)
    q, err = ik.solve(target, FaultSet(), HOME)
    R = arm.frame_placement(q).rotation
    assert err <= 1e-3 and np.degrees(np.arccos(-R[2, 2])) <= 10.0 + 1e-2
    far = np.array([0.9, 0.0, 0.05])  # out of reach: no pose within the bound gets there
    assert FaultAwareIK(arm, max_tilt_deg=1.0).solve(far, FaultSet(), HOME)[1] > 0.1


def test_episode_outcomes_move_beta_toward_the_actors_that_succeed_on_the_arm():
    """Equal critics (no TD evidence either way): prior 1's executed episodes fail, prior 2's succeed."""
    from bpm_control.learning.bpm.performance import outcome_log_likelihood

    c = BPMConfig(outcome_evidence="success")
    prior = make_prior(critic_value=-1.0)
    bpm = BPM(prior, c, seed=0, library=[make_prior(1, critic_value=-1.0), make_prior(2, critic_value=-1.0)])
    start = np.exp(bpm.belief.log_posterior)
    for _episode in range(3):
        bpm.proposer = 1
        bpm.fold_outcome(
            [True] * 40 + [False] * 10, {"is_success": False}
        )  # 80 % of the actions were prior 1's
        bpm.proposer = 2
        bpm.fold_outcome([True] * 40 + [False] * 10, {"is_success": True})
    assert bpm.beta[2] > 10 * bpm.beta[1]
    per_episode = 0.8 * (
        math.log(c.outcome_suited / c.outcome_unsuited)
        - math.log((1 - c.outcome_suited) / (1 - c.outcome_unsuited))
    )
    log_odds = bpm.belief.log_posterior - np.log(start)
    assert log_odds[2] - log_odds[1] == pytest.approx(3 * per_episode, rel=1e-3)
    assert log_odds[0] - log_odds[3] != 0  # the learner's 20 % shares counted; π0 never acted
    with pytest.raises(ValueError, match="sum to at most 1"):
        outcome_log_likelihood(np.array([0.7, 0.7]), True, 0.9, 0.2)


def test_final_errors_rank_the_executed_actors_by_the_exponential_model():
    """Graded outcomes (the default): 1.5 cm from the target speaks for an actor, 10 cm against it,
    each by the closed form w·[log(μu/μs) − e·(1/μs − 1/μu)]."""
    from bpm_control.learning.bpm.performance import error_log_likelihood

    c = BPMConfig()
    assert c.outcome_evidence == "error"
    bpm = BPM(
        make_prior(critic_value=-1.0),
        c,
        seed=0,
        library=[make_prior(1, critic_value=-1.0), make_prior(2, critic_value=-1.0)],
    )
    before = bpm.belief.log_posterior.copy()
    bpm.proposer = 1
    bpm.fold_outcome([True] * 50, {"position_error_m": 0.015, "is_success": True})
    bpm.proposer = 2
    bpm.fold_outcome([True] * 25 + [False] * 25, {"position_error_m": 0.10, "is_success": False})
    moved = bpm.belief.log_posterior - before
    mu_s, mu_u = c.outcome_suited_m, c.outcome_unsuited_m
    ratio = lambda e: math.log(mu_u / mu_s) - e * (1 / mu_s - 1 / mu_u)  # noqa: E731
    assert ratio(0.015) > 0 > ratio(0.10)
    assert moved[1] - moved[0] == pytest.approx(ratio(0.015), rel=1e-6)
    assert moved[2] - moved[0] == pytest.approx(0.5 * ratio(0.10), rel=1e-6)
    assert moved[3] - moved[0] == pytest.approx(0.5 * ratio(0.10), rel=1e-6)  # the learner's half
    with pytest.raises(ValueError, match="final_error_m"):
        error_log_likelihood(np.array([1.0]), float("nan"), 0.02, 0.06)


def test_the_learner_as_proposer_acts_alone_and_bpm_without_it_ranks_the_ensemble_only():
    bpm = BPM(
        make_prior(critic_value=-2.0, action=[0.1, 0.0]),
        paper(),
        seed=0,
        library=[make_prior(1, critic_value=5.0, action=[0.8, 0.0])],
    )
    assert bpm.member_names == ["pi0", "prior-1", "learner"]
    assert bpm.beta[2] == pytest.approx((1 - 0.02) * BPMConfig().learner_belief + 0.02 / 3)
    bpm.proposer = 2
    action, accepted, _ = bpm.decide(np.zeros(OBS, np.float32))
    assert not accepted and np.allclose(
        action, [0.1, 0.0], atol=1e-6
    )  # the prior's far better Q is not asked
    without = BPM(make_prior(), paper(learner_proposes=False), seed=0, library=[make_prior(1)])
    assert without.member_names == ["pi0", "prior-1"] and without.beta == pytest.approx([0.5, 0.5])


@pytest.mark.parametrize("bounds, carries_over", [(None, False), ((0.05, 2.0), True)])
def test_itae_gp_carries_a_fault_displacement_across_the_map_only_with_a_fitted_length_scale(
    bounds, carries_over
):
    """Six trials in one corner of the map, the hand 15 cm off in x each time (a fault moving the hand
    alike everywhere): a length scale fitted to them predicts the same 15 cm at the far corner;
    Cully's fixed 0.1 predicts the healthy map there."""
    from bpm_control.learning.baselines.itae import ITAE, ITAEConfig

    itae = ITAE(ITAEConfig(length_scale_bounds=bounds), seed=0)
    behaviour = itae.map.behaviour
    near = np.argsort(np.linalg.norm(behaviour - [0.1, 0.1], axis=1))[:6]
    far = int(np.argmin(np.linalg.norm(behaviour - [0.9, 0.9], axis=1)))
    shift = np.array([0.15, 0.0, 0.0])
    for elite in near:
        itae.tell(int(elite), itae.map.hand[elite] + shift)
    predicted = itae.predict()[0][far] - itae.map.hand[far]
    assert np.linalg.norm(predicted - shift) < 0.05 if carries_over else np.linalg.norm(predicted) < 0.02


def test_the_learners_own_episodes_bootstrap_like_plain_ddpg():
    """With own_episodes_plain, an episode where the learner drew itself leaves no "rejected"
    transitions: nothing in it leans on Q0 or joins the bias set."""
    from bpm_control.learning.bpm.bpm import OWN

    prior = make_prior(critic_value=-2.0)
    prior.config.batch_size = 8
    bpm = BPM(
        prior,
        paper(learning_starts=1_000, learner_belief=0.999, beta_floor=1e-6, own_episodes_plain=True),
        seed=0,
        library=[make_prior(1)],
        episode_steps=10,
    )
    bpm.learn(PointMassReach(horizon=10), 1, progress=False)
    assert bpm.episodes[0]["proposer"] == 2  # the learner drew itself
    n = bpm.learner.buffer.size
    assert n > 0 and (bpm.learner.buffer.flag[:n] == OWN).all()
    with torch.no_grad():
        bpm.learner.critic_target.net[-1].bias.fill_(-1.0)  # the learner's critic left Q0 (≡ −2)
    batch = bpm.learner.buffer.sample(8, np.random.default_rng(0))
    with torch.no_grad():
        s2 = bpm.learner.normalizer(batch[3])
        next_value = bpm.learner.critic_target(s2, bpm.learner.actor_target(s2))
        np.testing.assert_allclose(bpm._bootstrap(next_value, s2, batch).numpy(), next_value.numpy())
        assert float(bpm.bias_term(s2, torch.zeros(8, ACT), batch)) == 0.0


def test_the_model_candidate_acts_alone_is_credited_its_outcome_and_is_judged_by_its_own_critic():
    bpm = BPM(
        make_prior(critic_value=-2.0, action=[0.1, 0.0]),
        BPMConfig(model_proposes=True),
        seed=0,
        library=[make_prior(1, critic_value=5.0, action=[0.8, 0.0])],
    )
    assert bpm.member_names == ["pi0", "prior-1", "learner", "model"] and bpm.model_index == 3
    assert bpm.beta[3] == pytest.approx((1 - 0.02) * BPMConfig().model_belief + 0.02 / 4)
    bpm._model_policy = lambda obs: np.array([-0.4, 0.3])
    bpm.proposer = 3
    action, accepted, rho = bpm.decide(np.zeros(OBS, np.float32))
    assert not accepted and rho == 0.5 and np.allclose(action, [-0.4, 0.3])  # no filter, no network
    before = bpm.belief.log_posterior.copy()
    bpm.fold_outcome([False] * 50, {"position_error_m": 0.01, "is_success": True})
    moved = bpm.belief.log_posterior - before
    c = BPMConfig()
    credit = math.log(c.outcome_unsuited_m / c.outcome_suited_m) - 0.01 * (
        1 / c.outcome_suited_m - 1 / c.outcome_unsuited_m
    )
    assert moved[3] - moved[0] == pytest.approx(credit, rel=1e-6)  # only the actor that acted is credited
    assert moved[0] == pytest.approx(moved[1]) and moved[1] == pytest.approx(moved[2])
    # an episode the model did not execute: its β mass stays, the others move among themselves
    before = bpm.belief.log_posterior.copy()
    bpm.fold_evidence(transitions(50, reward=-1.0, seed=4), td_steps=1)
    after = bpm.belief.log_posterior
    assert after[3] == pytest.approx(before[3], abs=1e-12)
    assert np.ptp((after - before)[:3]) > 0.1  # the critics' evidence did move the others
    # an episode it executed: scored by its own critic Q_m, here one that mispredicts every value
    from bpm_control.learning.bpm.model_critic import ModelCritic

    steps = transitions(50, reward=-1.0, seed=5)
    episode = ModelCritic.stack(steps, [np.array([-0.4, 0.3])] * len(steps))
    with torch.no_grad():
        bpm.model_critic.critic.net[-1].bias.add_(50.0)
    before = bpm.belief.log_posterior.copy()
    bpm.fold_evidence(steps, td_steps=1, model_episode=episode)
    moved = bpm.belief.log_posterior - before
    cap = BPMConfig().episode_cap * len(steps) / bpm.belief.n_ref
    assert moved[3] == pytest.approx(moved[:3].max() - cap, abs=1e-6)  # the largest loss one episode allows


def test_the_model_critic_learns_on_the_models_own_episodes_only():
    """A `bpm-model` run on the point mass: Q_m trains on exactly the model's transitions, one TD
    step per transition, and the learner's episodes leave it untouched."""
    bpm = BPM(
        make_prior(critic_value=-2.0, action=[0.1, 0.0]),
        BPMConfig(model_proposes=True, model_belief=0.45, learner_belief=0.45, learning_starts=10_000),
        seed=3,
    )
    bpm._model_policy = lambda obs: np.array([0.5, -0.5])
    bpm._attach_model = lambda env: None
    bpm.learn(PointMassReach(horizon=10), 6, progress=False)
    by_model = [e for e in bpm.episodes if e["proposer"] == bpm.model_index]
    assert 0 < len(by_model) < 6  # both kinds of episode happened
    steps = sum(e["steps"] for e in by_model)
    assert len(bpm.model_critic) == steps and bpm.model_critic.updates == steps


def test_the_belief_fault_model_follows_the_estimators_belief_not_the_injected_faults():
    from bpm_control.estimation.fault_belief import FaultBelief
    from bpm_control.learning import ReachEnv
    from bpm_control.learning.bpm.model_candidate import belief_fault_model
    from bpm_control.learning.ddpg.shipped import load_pretrained

    env = ReachEnv(faults="offset:3@45", seed=0)
    model, prior = belief_fault_model(env), load_pretrained()
    obs, _ = env.reset(seed=0)
    assert model(obs[:8]).fault_set().joints == []  # a new episode: the estimator knows nothing yet
    for _ in range(15):
        obs, *_ = env.step(prior.act(obs))
    seen = model(obs[:8])
    assert seen.fault_set().joints == [3] and math.degrees(seen.offsets[2]) == pytest.approx(45.0, abs=1.0)
    told = FaultBelief()
    told.frozen_probability[5] = 0.9  # what the estimator says is what the model plans with
    env.controller.last_result.belief = told
    assert str(model(obs[:8]).fault_set()) == "frozen:6"


@pytest.mark.parametrize("target", [(0.18, -0.106, 0.05), (0.292, 0.15, 0.05), (0.233, 0.047, 0.05)])
def test_goal_poses_near_the_base_come_from_least_squares_without_ipopt(target):
    """Targets on the table near the base, from the posture an offset:3@45 arm starts in (its servo
    3 at HOME's link angle less 45°), planned on a healthy model (the estimator's belief before its
    first frame): from HOME's branch, least squares folded link 2 onto the base (12.2–12.9 mm, inside
    the 13 mm wanted) and IPOPT's random starts were needed (about a second a target). A seeded
    start that keeps its own branch finds a clear pose first."""
    from bpm_control.learning import ReachEnv
    from bpm_control.learning.baselines.oracle import Oracle, TrueFaultModel
    from bpm_control.learning.tasks.success import SUCCESS_POSITION_M
    from bpm_control.models import HOME

    env = ReachEnv(fault_model=TrueFaultModel)
    env.reset(seed=0)
    oracle = Oracle(env)
    asked = []
    for ik in (oracle.ik, oracle.tilt_ik):
        ik.candidates = lambda *a, **k: asked.append(a) or []
    start = HOME.copy()
    start[2] -= np.radians(45.0)
    model = oracle.fault_model(start)
    pose = oracle.goal_pose(np.array(target), model, start)
    on_target, clearance, error = oracle._score(pose, model.offsets, np.array(target))
    assert not asked  # IPOPT was never asked
    assert on_target and -error <= SUCCESS_POSITION_M / 4
    assert clearance >= oracle.clearance
