"""Bayesian Policy Morphing (our first reading of the paper's Algorithm 1; docs/design.md).

    prior π0, fixed critic Q0, behaviour ensemble {(π_k, Q_k)} — all from pretraining, never updated
    β_t(k) ∝ β_{t−1}(k) · p(G | Q_k)^(1/T), mixed with a floor       confidence over members (eq. 2)
    φ̂ ~ β                                                            Thompson sampling, per episode
    ρ(s) = Σ_k β_k · 1[Q_k(s, π_φ̂(s)) > Q_k(s, π_θ(s))]             value-improvement probability
    a = π_φ̂(s) if ρ > κ else π_θ(s)                                  the accept / reject filter
    actor loss = DDPG's + λ·c(β)·1[accepted]·‖π_θ(s) − Σ_k β_k π_k(s)‖²   biased policy search
The learner π_θ, Q start from π0, Q0 and learn from a fresh adaptation buffer (with hindsight goals,
as in pretraining). `filter=False` accepts every proposal (the paper's ablation).

Multiple representations (the paper's eq. 3): with `library=[prior_a, ...]` (priors pretrained
with some joints faulted) their ensembles join the behaviour ensemble, each member evaluated with
its own prior's observation statistics; β's mass per prior then picks the prior the learner starts
from again (at most once, within the first `select_until` episodes) — Bayesian Policy Reuse.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields
from typing import Callable

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from bpm_control.learning.common.checkpoint import load_checkpoint, save_atomic
from bpm_control.learning.common.episodes import episode_record
from bpm_control.learning.common.memory import release_free_memory
from bpm_control.learning.common.networks import Actor, Critic
from bpm_control.learning.common.seeds import training_episode_seed
from bpm_control.learning.ddpg.ddpg import DDPG

KIND = "bpm_control.bpm"


@dataclass
class BPMConfig:
    kappa: float = 0.5  # acceptance threshold on ρ (the paper writes β for it too)
    filter: bool = True  # False: every proposal accepted (BPM without filter)
    likelihood_sigma: float = 0.5  # σ of the Gaussian likelihood of observed returns G_t given Q_k
    temperature: float = 1.0  # T in β ∝ β · p^(1/T)
    beta_floor: float = 0.02  # β is mixed with uniform by this much: it never collapses
    bias_weight: float = 1.0  # λ, the bias hyperparameter
    rho: str = "vote"  # "vote": Σ β_k 1[...]; "gaussian": Φ(mean / std of the β-weighted gaps)
    noise_sigma: float = 0.1  # exploration noise while adapting
    learning_starts: int = 200  # adaptation steps before the first update
    updates_per_step: int = 1
    buffer_size: int = 100_000
    select_threshold: float = 0.6  # β mass a library prior needs for the learner to restart from it
    select_until: int = 5  # ... within this many episodes


@dataclass
class Member:
    actor: Actor
    critic: Critic
    normalizer: torch.nn.Module
    prior: int  # 0 = the main prior, 1.. = library priors


class BPM:
    """Adapts a pretrained DDPG agent (with its behaviour ensemble) to a changed arm."""

    def __init__(self, prior: DDPG, config: BPMConfig | None = None, seed: int = 0,
                 library: list[DDPG] | tuple[DDPG, ...] = ()) -> None:
        priors = [prior, *library]
        for k, p in enumerate(priors):
            if not p.state.ensemble:
                raise ValueError(f"prior {k} has no behaviour ensemble (pretrain with ensemble_size > 0)")
            if (p.obs_dim, p.act_dim) != (prior.obs_dim, prior.act_dim):
                raise ValueError(f"library prior {k} has other observation / action sizes than the main prior")
        self.config = config or BPMConfig()
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.priors = priors
        self.learner = self._learner_from(prior)
        self.learner_prior = 0
        self.q0 = copy.deepcopy(prior.critic).eval()  # the fixed critic Q0
        self.q0_normalizer = copy.deepcopy(prior.normalizer)
        self.members: list[Member] = []
        for k, p in enumerate(priors):
            normalizer = copy.deepcopy(p.normalizer)
            for snap in p.state.ensemble:
                actor = Actor(p.obs_dim, p.act_dim, p.config.hidden, p.config.batch_norm)
                critic = Critic(p.obs_dim, p.act_dim, p.config.hidden, p.config.batch_norm)
                actor.load_state_dict(snap["actor"])
                critic.load_state_dict(snap["critic"])
                self.members.append(Member(actor.eval(), critic.eval(), normalizer, k))
        for net in [self.q0, *[m.actor for m in self.members], *[m.critic for m in self.members]]:
            for p in net.parameters():
                p.requires_grad_(False)
        self.log_beta = np.full(len(self.members), -math.log(len(self.members)))
        self.proposer = 0
        self.episodes: list[dict] = []
        self.steps = 0

    def _learner_from(self, prior: DDPG) -> DDPG:
        c = self.config
        return DDPG.warm_start(prior, self.seed, noise_sigma=c.noise_sigma, learning_starts=c.learning_starts,
                               buffer_size=c.buffer_size, ensemble_size=0, random_warmup=False)

    @property
    def prior_mass(self) -> np.ndarray:
        """β summed per prior (eq. 3's belief over representations)."""
        mass = np.zeros(len(self.priors))
        np.add.at(mass, [m.prior for m in self.members], self.beta)
        return mass

    def _maybe_switch_prior(self) -> None:
        """Restart the learner from the library prior β believes in (Bayesian Policy Reuse)."""
        if len(self.priors) == 1 or len(self.episodes) > self.config.select_until or self.learner_prior != 0:
            return
        best = int(np.argmax(self.prior_mass))
        if best != self.learner_prior and self.prior_mass[best] >= self.config.select_threshold:
            buffer = self.learner.buffer
            self.learner = self._learner_from(self.priors[best])
            self.learner.buffer = buffer  # what was seen on this arm stays
            self.learner_prior = best

    # --- the posterior over members -----------------------------------------------------------
    @property
    def K(self) -> int:
        return len(self.members)

    @property
    def beta(self) -> np.ndarray:
        """β with the floor: (1 − ε)·posterior + ε/K."""
        post = np.exp(self.log_beta - self.log_beta.max())
        post /= post.sum()
        return (1 - self.config.beta_floor) * post + self.config.beta_floor / self.K

    @property
    def confidence(self) -> float:
        """1 − H(β)/log K: 0 while β is uniform, → 1 as it settles on a member."""
        b = self.beta
        return float(1.0 - (-(b * np.log(b)).sum()) / math.log(self.K)) if self.K > 1 else 1.0

    def update_beta(self, states: np.ndarray, actions: np.ndarray, returns: np.ndarray) -> None:
        """β_t(k) ∝ β_{t−1}(k) · exp(mean_t log N(G_t; Q_k(s_t, a_t), σ²) / T)."""
        with torch.no_grad():
            obs = torch.as_tensor(states, dtype=torch.float32)
            a = torch.as_tensor(actions, dtype=torch.float32)
            q = np.stack([m.critic(m.normalizer(obs), a).squeeze(-1).numpy() for m in self.members])  # K × n
        sigma = self.config.likelihood_sigma
        loglik = -0.5 * ((returns[None, :] - q) / sigma) ** 2 - math.log(sigma * math.sqrt(2 * math.pi))
        posterior = np.log(self.beta) + loglik.mean(axis=1) / self.config.temperature
        self.log_beta = posterior - np.logaddexp.reduce(posterior)

    def sample_proposer(self) -> int:
        """Thompson sampling: a member drawn with probability β."""
        self.proposer = int(self.rng.choice(self.K, p=self.beta))
        return self.proposer

    # --- the filter ------------------------------------------------------------------------------
    def value_improvement_probability(self, obs: torch.Tensor, proposed: torch.Tensor, current: torch.Tensor) -> float:
        """ρ = P[Q(s, proposed) > Q(s, current)] over the β-weighted critic ensemble (raw obs, 1 × n)."""
        with torch.no_grad():
            gaps = []
            for m in self.members:
                s = m.normalizer(obs)
                gaps.append(float(m.critic(s, proposed) - m.critic(s, current)))
            gaps = np.array(gaps)
        b = self.beta
        if self.config.rho == "gaussian":
            mean = float(b @ gaps)
            std = math.sqrt(float(b @ (gaps - mean) ** 2)) + 1e-9
            return 0.5 * (1.0 + math.erf(mean / (std * math.sqrt(2.0))))
        return float(b @ (gaps > 0))

    def decide(self, obs: np.ndarray) -> tuple[np.ndarray, bool, float]:
        """(action without noise, accepted, value estimate) for one state."""
        with torch.no_grad():
            raw = torch.as_tensor(obs, dtype=torch.float32)[None]
            current = self.learner.actor(self.learner.normalizer(raw))
            member = self.members[self.proposer]
            proposed = member.actor(member.normalizer(raw))
            if not self.config.filter:
                accepted = True
            else:
                accepted = self.value_improvement_probability(raw, proposed, current) > self.config.kappa
            if accepted:
                value = float(sum(bk * float(m.critic(m.normalizer(raw), proposed))
                                  for bk, m in zip(self.beta, self.members)))
                action = proposed
            else:  # rejected: π_θ acts, and the value of this state comes from the fixed Q0
                value = float(self.q0(self.q0_normalizer(raw), current))
                action = current
        return action[0].detach().numpy().astype(np.float64), accepted, value

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The adapted policy π_θ, greedy (what is evaluated after adaptation)."""
        return self.learner.act(obs)

    # --- learning ------------------------------------------------------------------------------
    def _bias_term(self, s: torch.Tensor, pi: torch.Tensor, batch: tuple) -> torch.Tensor:
        weight = self.config.bias_weight * self.confidence
        accepted = batch[5]
        if weight <= 0 or float(accepted.sum()) == 0:
            return torch.zeros(())
        with torch.no_grad():
            b = torch.as_tensor(self.beta, dtype=torch.float32)
            obs = batch[0]
            target = sum(bk * m.actor(m.normalizer(obs)) for bk, m in zip(b, self.members))
        return weight * (accepted * (pi - target) ** 2).sum() / accepted.sum().clamp(min=1.0)

    def learn(self, env: gym.Env, episodes: int, callback: Callable[["BPM"], None] | None = None,
              progress: bool = True) -> list[dict]:
        """Adapt for `episodes` more episodes on `env` (whatever faults it carries)."""
        relabel = getattr(env.unwrapped, "relabel", None)
        gamma = self.learner.config.gamma
        for _ in tqdm(range(episodes), disable=not progress, desc="bpm", unit="ep"):
            episode = len(self.episodes)
            obs, info = env.reset(seed=training_episode_seed(self.seed, episode))
            self.sample_proposer()
            states, actions, rewards, transitions, accepted_flags = [], [], [], [], []
            done = False
            while not done:
                action, accepted, _ = self.decide(obs)
                action = np.clip(action + self.config.noise_sigma * self.rng.standard_normal(action.shape), -1, 1)
                next_obs, reward, terminated, truncated, info = env.step(action)
                self.learner.buffer.add(obs, action, reward, next_obs, terminated, float(accepted))
                transitions.append((obs, action, next_obs, float(accepted)))
                states.append(obs)
                actions.append(action)
                rewards.append(reward)
                accepted_flags.append(accepted)
                obs, done = next_obs, terminated or truncated
                self.steps += 1
                if self.steps >= self.config.learning_starts:
                    for _ in range(self.config.updates_per_step):
                        self.learner.update(actor_extra=self._bias_term)
            if relabel is not None:
                self.learner.add_hindsight(transitions, relabel, env.unwrapped.achieved_goal, self.rng)
            returns = np.zeros(len(rewards))
            g = 0.0
            for t in reversed(range(len(rewards))):
                g = rewards[t] + gamma * g
                returns[t] = g
            self.update_beta(np.array(states), np.array(actions), returns)
            self._maybe_switch_prior()
            self.episodes.append(episode_record(
                episode, sum(rewards), info, accept_rate=float(np.mean(accepted_flags)), proposer=self.proposer,
                beta=self.beta.tolist(), prior_mass=self.prior_mass.tolist(), learner_prior=self.learner_prior))
            release_free_memory()
            if callback is not None:
                callback(self)
        return self.episodes

    # --- persistence ---------------------------------------------------------------------------
    def save(self, path) -> None:
        save_atomic({"kind": KIND, "config": dict(self.config.__dict__), "seed": self.seed,
                     "learner_prior": self.learner_prior,
                     "learner": self.learner.state_dict(with_buffer=False),
                     "log_beta": torch.from_numpy(self.log_beta.copy()), "episodes": self.episodes}, path)

    @classmethod
    def load(cls, path, prior: DDPG, library: list[DDPG] | tuple[DDPG, ...] = ()) -> "BPM":
        """A saved adaptation; one ValueError naming a missing or unknown field."""
        state = load_checkpoint(path, KIND)
        missing = [k for k in ("config", "seed", "learner", "log_beta", "episodes") if k not in state]
        if missing:
            raise ValueError(f"BPM checkpoint {str(path)!r} lacks the field {missing[0]!r}")
        known = {f.name for f in fields(BPMConfig)}
        unknown = sorted(set(state["config"]) - known)
        if unknown:
            raise ValueError(f"BPM checkpoint {str(path)!r} has an unknown config field {unknown[0]!r}")
        agent = cls(prior, BPMConfig(**state["config"]), int(state["seed"]), library)
        agent.learner_prior = int(state.get("learner_prior", 0))
        agent.learner.load_state_dict(state["learner"])
        agent.log_beta = state["log_beta"].numpy().copy()
        agent.episodes = list(state["episodes"])
        return agent
