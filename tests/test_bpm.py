"""BPM's pieces on constructed ensembles, and the oracle."""
import math

import numpy as np
import pytest
import torch
from torch import nn

from bpm_control.learning.bpm.bpm import BPM, BPMConfig
from bpm_control.learning.ddpg.ddpg import DDPG, DDPGConfig
from point_mass import PointMassReach

OBS, ACT = 4, 2


class ConstantCritic(nn.Module):
    def __init__(self, value: float) -> None:
        super().__init__()
        self.value = value
        self.dummy = nn.Parameter(torch.zeros(()))

    def forward(self, s, a):
        return torch.full((s.shape[0], 1), self.value)


class PreferCritic(nn.Module):
    """Q(s, a) = w·a: prefers actions along w."""

    def __init__(self, w) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.tensor(w, dtype=torch.float32))

    def forward(self, s, a):
        return (a * self.w).sum(-1, keepdim=True)


class FixedActor(nn.Module):
    def __init__(self, action) -> None:
        super().__init__()
        self.a = nn.Parameter(torch.tensor(action, dtype=torch.float32))

    def forward(self, s):
        return self.a.expand(s.shape[0], -1)


def make_bpm(k: int = 2, **config) -> BPM:
    prior = DDPG(OBS, ACT, DDPGConfig(hidden=(16, 16), ensemble_size=k), seed=0)
    prior.state.ensemble = [prior._snapshot() for _ in range(k)]
    return BPM(prior, BPMConfig(**config), seed=0)


def test_beta_moves_toward_the_member_that_predicts_returns():
    bpm = make_bpm(2, beta_floor=0.02, likelihood_sigma=0.5)
    bpm.members[0].critic, bpm.members[1].critic = ConstantCritic(-1.0), ConstantCritic(-3.0)
    states, actions = np.zeros((20, OBS)), np.zeros((20, ACT))
    rng = np.random.default_rng(0)
    for _ in range(5):
        bpm.update_beta(states, actions, -1.0 + 0.1 * rng.standard_normal(20))
    assert bpm.beta[0] > 0.95


def test_beta_does_not_collapse_on_one_noisy_episode():
    bpm = make_bpm(2, beta_floor=0.05, likelihood_sigma=0.5)
    bpm.members[0].critic, bpm.members[1].critic = ConstantCritic(-1.0), ConstantCritic(-3.0)
    bpm.update_beta(np.zeros((10, OBS)), np.zeros((10, ACT)), np.full(10, -100.0))  # a wild outlier episode
    assert bpm.beta.min() >= 0.05 / 2 - 1e-12  # the floor: never below ε/K
    assert math.isclose(bpm.beta.sum(), 1.0)


def test_rho_equals_its_closed_form_on_two_members():
    bpm = make_bpm(2)
    bpm.log_beta = np.log(np.array([0.7, 0.3]))
    bpm.members[0].critic = PreferCritic([1.0, 0.0])  # rates the proposal higher
    bpm.members[1].critic = PreferCritic([-1.0, 0.0])  # rates it lower
    s = torch.zeros(1, OBS)
    proposed, current = torch.tensor([[0.5, 0.0]]), torch.tensor([[0.0, 0.0]])
    b = bpm.beta
    assert bpm.value_improvement_probability(s, proposed, current) == pytest.approx(b[0])
    bpm.config.rho = "gaussian"
    gaps = np.array([0.5, -0.5])
    mean = b @ gaps
    std = math.sqrt(b @ (gaps - mean) ** 2)
    expected = 0.5 * (1 + math.erf(mean / (std * math.sqrt(2))))
    assert bpm.value_improvement_probability(s, proposed, current) == pytest.approx(expected, rel=1e-6)


def test_filter_accepts_better_and_rejects_worse_proposals():
    bpm = make_bpm(2, kappa=0.5)
    for member in bpm.members:
        member.actor = FixedActor([0.8, 0.0])
    bpm.learner.actor = FixedActor([0.0, 0.0])
    for member in bpm.members:
        member.critic = PreferCritic([1.0, 0.0])  # the proposal is better
    action, accepted, _ = bpm.decide(np.zeros(OBS, np.float32))
    assert accepted and np.allclose(action, [0.8, 0.0])
    for member in bpm.members:
        member.critic = PreferCritic([-1.0, 0.0])  # the proposal is worse
    action, accepted, value = bpm.decide(np.zeros(OBS, np.float32))
    assert not accepted and np.allclose(action, [0.0, 0.0])
    assert value == pytest.approx(float(bpm.q0(torch.zeros(1, OBS), torch.zeros(1, ACT))))  # Q0 values it
    nofilter = make_bpm(2, filter=False)
    for member in nofilter.members:
        member.critic = PreferCritic([-1.0, 0.0])
        member.actor = FixedActor([0.8, 0.0])
    assert all(nofilter.decide(np.zeros(OBS, np.float32))[1] for _ in range(10))


def test_thompson_frequencies_match_beta():
    bpm = make_bpm(4)
    bpm.log_beta = np.log(np.array([0.1, 0.2, 0.3, 0.4]))
    n = 4000
    counts = np.bincount([bpm.sample_proposer() for _ in range(n)], minlength=4)
    expected = n * bpm.beta
    chi2 = ((counts - expected) ** 2 / expected).sum()
    assert chi2 < 16.27  # χ²(3) at p = 0.001


def test_same_seed_same_learning_curve():
    def curve(seed):
        bpm = make_bpm(2, learning_starts=20)
        bpm.seed = seed
        bpm.rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        bpm.learner.config.batch_size = 16
        return [e["return"] for e in bpm.learn(PointMassReach(horizon=10), 6, progress=False)]

    assert curve(3) == curve(3)
    assert curve(3) != curve(4)


def test_bias_term_pulls_toward_the_ensemble_only_on_accepted_states():
    bpm = make_bpm(2)
    bpm.log_beta = np.log(np.array([0.999, 0.001]))
    for member in bpm.members:
        member.actor = FixedActor([0.5, -0.5])
    s = torch.zeros(4, OBS)
    pi = torch.zeros(4, ACT)
    obs = torch.zeros(4, OBS)
    none_accepted = (obs,) + (None,) * 4 + (torch.zeros(4, 1),)
    assert float(bpm._bias_term(s, pi, none_accepted)) == 0.0
    all_accepted = (obs,) + (None,) * 4 + (torch.ones(4, 1),)
    assert float(bpm._bias_term(s, pi, all_accepted)) > 0.0


def test_oracle_ik_and_execution_with_a_frozen_joint(arm):
    from bpm_control.learning import ReachEnv
    from bpm_control.controllers.ik import FaultAwareIK
    from bpm_control.learning.baselines.oracle import Oracle
    from bpm_control.sim import HOME, FaultSet

    target = np.array([0.27, 0.05, 0.05])
    faults = FaultSet.parse("frozen:4")
    ik = FaultAwareIK(arm)
    q, err = ik.solve(target, faults, HOME)
    assert err <= 1e-3 and q[3] == pytest.approx(HOME[3])
    env = ReachEnv(faults=faults)
    obs, info = env.reset(seed=0, options={"target": target})
    oracle = Oracle(env)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(oracle(obs))
        done = terminated or truncated
    assert info["position_error_m"] <= 0.02


def test_library_prior_is_selected_by_beta_and_saved_with_it(tmp_path):
    main_prior = DDPG(OBS, ACT, DDPGConfig(hidden=(16, 16), ensemble_size=2), seed=0)
    main_prior.state.ensemble = [main_prior._snapshot() for _ in range(2)]
    faulted = DDPG(OBS, ACT, DDPGConfig(hidden=(16, 16), ensemble_size=2), seed=5)
    faulted.state.ensemble = [faulted._snapshot() for _ in range(2)]
    bpm = BPM(main_prior, BPMConfig(select_threshold=0.6), seed=0, library=[faulted])
    assert bpm.K == 4 and [m.prior for m in bpm.members] == [0, 0, 1, 1]
    for m in bpm.members:  # the library's critics predict the returns this arm gives
        m.critic = ConstantCritic(-1.0 if m.prior == 1 else -4.0)
    bpm.update_beta(np.zeros((20, OBS)), np.zeros((20, ACT)), np.full(20, -1.0))
    assert bpm.prior_mass[1] > 0.9
    bpm._maybe_switch_prior()
    assert bpm.learner_prior == 1
    obs = np.full(OBS, 0.3, np.float32)
    np.testing.assert_allclose(bpm.act(obs), faulted.act(obs))
    bpm.save(tmp_path / "bpm.pt")
    again = BPM.load(tmp_path / "bpm.pt", main_prior, library=[faulted])
    assert again.learner_prior == 1
    np.testing.assert_allclose(again.act(obs), faulted.act(obs))


@pytest.mark.parametrize("spec", ["offset:3@45", "imprecise:2@10"])
def test_oracle_plans_with_the_true_fault_model_and_reaches(spec):
    """Told the faults, the oracle's QP plans with the true offsets and draws: an upper bound again."""
    from bpm_control.learning import ReachEnv, evaluate
    from bpm_control.learning.baselines.oracle import Oracle, TrueFaultModel

    env = ReachEnv(faults=spec)
    oracle = Oracle(env)
    assert isinstance(env.controller.estimator, TrueFaultModel)
    result = evaluate(oracle, env, 6, seed=3)
    assert result["success_rate"] >= 5 / 6
    assert result["self_contacts"] == 0 and result["table_contacts"] == 0
    told = env.controller.estimator.update(None, None)
    assert told.offset_rad == pytest.approx(env.plant.hidden_offset[:7], abs=1e-12)


@pytest.mark.parametrize("damage, message", [("drop:log_beta", "lacks the field 'log_beta'"),
                                             ("config:wobble", "unknown config field 'wobble'")])
def test_a_damaged_bpm_checkpoint_names_the_field(tmp_path, damage, message):
    from bpm_control.learning.common.checkpoint import load_checkpoint, save_atomic

    prior = DDPG(OBS, ACT, DDPGConfig(hidden=(16, 16), ensemble_size=2), seed=0)
    prior.state.ensemble = [prior._snapshot() for _ in range(2)]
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
