"""Bayesian Policy Morphing (Algorithm 1 of the paper, as docs/design.md reads it).

    ensemble {(π_k, Q_k)}: π0 and the library's priors (other arms); actors fixed, critics learn here
    candidates: the ensemble and the learner itself (its current policy: a past policy update);
                with `model_proposes` also the fault-aware IK under the safety layer's fault belief,
                judged by TD through its own critic Q_m (model_critic.py) on its own episodes only
    δ_k = r + γ·Q_k(s', π_k(s')) − Q_k(s, a)                         bootstrapped TD residuals
    β(k) ∝ β(k) · N(δ_k; 0, σ²)^(1/T), σ fitted, floor ε              confidence (eq. 2)
    β(k) ∝ β(k) · P(episode outcome | k suits the arm)               the executed actors' record
    φ̂ ~ β                                                            Thompson sampling
    ρ = Φ((Q_φ̂(s, π_φ̂(s)) − Q_θ(s, π_θ(s))) / √(σ_φ̂² + σ_θ²))       value-improvement probability
    a = π_φ̂(s) if ρ > κ (accepted: s joins the bias set) else π_θ(s)  the filter (φ̂ = learner: π_θ(s))
    rejected: V(s') in Q_θ's target ← (1 − w)·Q_θ' + w·Q0              V(s) ← FixedCritic
    actor loss = −Q_θ(s, π_θ(s)) + λ·|Q̄|·c(β)·‖π_θ(s) − Σ β_k π_k(s)‖² on accepted states
    after `select_after` episodes: restart π_θ, Q_θ from the prior β believes in (eq. 3; off by default)
The learner π_θ, Q_θ start from π0, Q0 and learn (DDPG + hindsight goals) from a fresh buffer.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np
import torch
from tqdm import tqdm

from bpm_control.learning.bpm.config import BPMConfig
from bpm_control.learning.bpm.ensemble import BehaviourEnsemble, MemberInfo, n_step_targets
from bpm_control.learning.bpm.model_candidate import belief_reach
from bpm_control.learning.bpm.model_critic import ModelCritic
from bpm_control.learning.bpm.performance import error_log_likelihood, outcome_log_likelihood
from bpm_control.learning.bpm.selection import episode_residuals, make_belief, select_prior, transitions_batch
from bpm_control.learning.bpm.value_improvement import value_improvement_probability
from bpm_control.learning.common.checkpoint import load_checkpoint, save_atomic
from bpm_control.learning.common.episodes import episode_record
from bpm_control.learning.common.memory import release_free_memory
from bpm_control.learning.common.replay_buffer import Batch
from bpm_control.learning.common.seeds import training_episode_seed
from bpm_control.learning.ddpg.ddpg import DDPG
from bpm_control.learning.tasks.success import EPISODE_STEPS  # the evidence unit of β

logger = logging.getLogger(__name__)

KIND = "bpm_control.bpm"
# the replay flag of a transition: the proposal was accepted (s joins the bias set), rejected (its
# bootstrap leans on Q0), or none was made (the learner drew itself: plain DDPG, as fine-tuning)
ACCEPTED, REJECTED, OWN = 1.0, 0.0, -1.0


class BPM:
    """Adapts π0 to a changed arm with a behaviour ensemble of π0 and the library's priors."""

    def __init__(
        self,
        prior: DDPG,
        config: BPMConfig | None = None,
        seed: int = 0,
        library: Sequence[DDPG] = (),
        library_infos: Sequence[MemberInfo] | None = None,
        episode_steps: int = EPISODE_STEPS,
    ) -> None:
        if library_infos is None:
            library_infos = [MemberInfo(f"prior-{i + 1}", "unknown") for i in range(len(library))]
        if len(library_infos) != len(library):
            raise ValueError(f"{len(library)} library priors but {len(library_infos)} infos")
        self.config = config or BPMConfig()
        c = self.config
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.priors = [prior, *library]
        self.ensemble = BehaviourEnsemble(
            self.priors,
            [MemberInfo("pi0", "none"), *library_infos],
            prior.config.gamma,
            c.member_critic_lr,
            prior.config.tau,
        )
        k = self.ensemble.k
        own = [c.learner_belief] * c.learner_proposes + [c.model_belief] * c.model_proposes
        initial = None  # candidates K, K + 1: the learner, then the model (each when it proposes)
        if own:
            initial = np.append(np.full(k, (1 - sum(own)) / k), own)
        self.belief = make_belief(k + len(own), c, episode_steps, initial)
        self._model_policy = None  # the model candidate's ModelReach, bound to the env being adapted on
        self.model_critic = (
            ModelCritic(prior, c.member_critic_lr, prior.config.tau, c.member_batch_size, seed)
            if c.model_proposes
            else None
        )
        self.learner = self._learner_from(prior)
        self.learner_prior = 0
        self.q0 = copy.deepcopy(prior.critic).eval()  # the fixed critic Q0, never updated
        self.q0_normalizer = copy.deepcopy(prior.normalizer)
        for p in self.q0.parameters():
            p.requires_grad_(False)
        self.member_sigma = np.full(self.ensemble.k, math.nan)  # each member critic's TD residual RMS
        self.learner_sigma = math.nan
        self.proposer = 0
        self.episodes: list[dict] = []
        self.steps = 0

    def _learner_from(self, prior: DDPG) -> DDPG:
        c = self.config
        return DDPG.warm_start(
            prior,
            self.seed,
            noise_sigma=c.noise_sigma,
            learning_starts=c.learning_starts,
            buffer_size=c.buffer_size,
            ensemble_size=0,
            random_warmup=False,
        )

    @property
    def K(self) -> int:
        return self.ensemble.k

    @property
    def beta(self) -> np.ndarray:
        return self.belief.beta

    @property
    def member_names(self) -> list[str]:
        """The candidates β ranks: the ensemble's members, then "learner" and "model" when they propose."""
        c = self.config
        return (
            [i.name for i in self.ensemble.infos]
            + ["learner"] * c.learner_proposes
            + ["model"] * c.model_proposes
        )

    @property
    def learner_proposing(self) -> bool:
        return self.config.learner_proposes and self.proposer == self.ensemble.k

    @property
    def model_index(self) -> int | None:
        """β's index of the model candidate (None without it)."""
        return self.ensemble.k + self.config.learner_proposes if self.config.model_proposes else None

    @property
    def model_proposing(self) -> bool:
        return self.proposer == self.model_index

    # --- the filter ----------------------------------------------------------------------------
    def _sigma(self, value: float) -> float:
        return value if math.isfinite(value) and value > 0 else self.config.initial_sigma

    def decide(self, obs: np.ndarray) -> tuple[np.ndarray, bool, float]:
        """(action without noise, accepted, ρ) for one state."""
        if self.model_proposing:  # acts alone, as the learner does
            return self._model_policy(obs), False, 0.5
        raw = torch.as_tensor(obs, dtype=torch.float32)[None]
        with torch.no_grad():
            own = self.learner.actor(self.learner.normalizer(raw))
        if self.learner_proposing:  # nothing to filter: ρ = P[Q_θ > Q_θ] = 1/2
            return own[0].numpy().astype(np.float64), False, 0.5
        with torch.no_grad():
            s = self.learner.normalizer(raw)
            learner_value = float(self.learner.critic(s, own))
            proposals = self.ensemble.actions(raw)  # [K, 1, act]
            if self.config.rho_critic == "learner":
                proposer_value = float(self.learner.critic(s, proposals[self.proposer]))
                proposer_sigma = self._sigma(self.learner_sigma)
            else:
                proposer_value = float(self.ensemble.values(raw, proposals)[self.proposer, 0])
                proposer_sigma = self._sigma(self.member_sigma[self.proposer])
        rho = value_improvement_probability(
            proposer_value, learner_value, proposer_sigma, self._sigma(self.learner_sigma)
        )
        accepted = (not self.config.filter) or rho > self.config.kappa
        action = proposals[self.proposer] if accepted else own
        return action[0].numpy().astype(np.float64), accepted, rho

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The adapted policy π_θ, greedy."""
        return self.learner.act(obs)

    @property
    def deploys_model(self) -> bool:
        """Whether `policy` deploys the model candidate (β believes in it most)."""
        return bool(self.config.model_proposes and int(np.argmax(self.beta)) == self.model_index)

    def policy(self, env: gym.Env) -> Callable[[np.ndarray], np.ndarray]:
        """What BPM deploys on `env` after adaptation (what is evaluated): the model candidate's
        reach on that env's fault belief when β believes in it most, else π_θ greedy."""
        return belief_reach(env) if self.deploys_model else self.act

    # --- the learner's objective ---------------------------------------------------------------
    def bias_term(self, s: torch.Tensor, pi: torch.Tensor, batch: Batch) -> torch.Tensor:
        """λ·|Q̄|·c(β)·‖π_θ(s) − Σ β_k π_k(s)‖² averaged over the batch's accepted states (the
        learner's own share of β pulls toward its own action: no pull)."""
        accepted = (batch.flag == ACCEPTED).float()
        weight = self.config.bias_weight * self.belief.confidence
        if weight <= 0 or float(accepted.sum()) == 0:
            return torch.zeros(())
        with torch.no_grad():
            b = torch.as_tensor(self.beta, dtype=torch.float32)[:, None, None]
            actions = self.ensemble.actions(batch.obs)
            own = self.config.learner_proposes + self.config.model_proposes  # their shares: no pull
            if own:
                actions = torch.cat([actions, pi.detach()[None].expand(own, -1, -1)])
            target = (b * actions).sum(0)
            scale = self.learner.critic(s, pi).abs().mean()
        distance = ((pi - target) ** 2).sum(-1, keepdim=True)
        return weight * scale * (accepted * distance).sum() / accepted.sum()

    def fixed_critic_weight(self) -> float:
        c = self.config
        if c.rejected_value == "unused":
            return 0.0
        return c.fixed_critic_weight * 0.5 ** (len(self.episodes) / c.fixed_critic_halflife)

    def _bootstrap(self, next_value: torch.Tensor, s2: torch.Tensor, batch: Batch) -> torch.Tensor:
        """Rejected transitions bootstrap partly from Q0 (V(s) ← FixedCritic)."""
        w = self.fixed_critic_weight()
        if w <= 0:
            return next_value
        rejected = (batch.flag == REJECTED).float()
        q0 = self.q0(self.q0_normalizer(batch.next_obs), self.learner.actor_target(s2))
        return next_value + w * rejected * (q0 - next_value)

    def _update(self) -> None:
        for _ in range(self.config.updates_per_step):
            self.learner.update(actor_extra=self.bias_term, bootstrap=self._bootstrap)
            if self.config.member_critics == "learn":
                self.ensemble.update(self.learner.buffer.sample(self.config.member_batch_size, self.rng))

    # --- the confidence β --------------------------------------------------------------------------
    def fold_evidence(
        self, transitions: list[tuple], td_steps: int = 1, model_episode: list[torch.Tensor] | None = None
    ) -> None:
        """β and the critics' σ from the TD residuals of real (not relabelled) transitions (ρ's σ's
        always from one-step residuals: they are the critics' own TD errors). The model candidate is
        scored by its own critic on `model_episode` (the same transitions, stacked with its actions
        at each next state, when it executed them); on other transitions its evidence is neutral."""
        batch = transitions_batch(transitions)
        one_step = self.ensemble.residuals(*batch).numpy()
        residuals = one_step if td_steps == 1 else episode_residuals(self.ensemble, transitions, td_steps)
        learner_one_step = self._learner_residuals(batch, 1)
        if self.config.learner_proposes:
            learner = learner_one_step if td_steps == 1 else self._learner_residuals(batch, td_steps)
            residuals = np.concatenate([residuals, learner.numpy()])
        neutral = None
        if self.model_critic is not None:
            if model_episode is None:
                neutral = self.model_index
            else:
                residuals = np.concatenate([residuals, self.model_critic.residuals(model_episode, td_steps)])
        self.belief.update(residuals, self.config.td_evidence_weight, neutral=neutral)
        self._track_sigmas(one_step, learner_one_step)

    def _learner_residuals(self, batch: tuple, td_steps: int) -> torch.Tensor:
        """The learner's own n-step residuals on an episode (as the members' in
        `episode_residuals`): [1, T]."""
        obs, act, rew, next_obs, done = batch
        learner = self.learner
        with torch.no_grad():
            s, s2 = learner.normalizer(obs), learner.normalizer(next_obs)
            v_next = (learner.critic(s2, learner.actor(s2)) * (1 - done))[:, 0][None]
            targets = n_step_targets(rew[:, 0], v_next, learner.config.gamma, td_steps)
            return targets - learner.critic(s, act)[:, 0][None]

    def fold_outcome(self, accepted_flags: list[bool], info: dict) -> None:
        """β from the episode's outcome (`info` of its last step), each candidate credited with its
        share of the executed actions."""
        share = np.zeros(self.belief.k)
        accepted = float(np.mean(accepted_flags))
        if self.model_proposing:
            share[self.proposer] = 1.0
        else:
            share[self.proposer] += accepted
            if self.config.learner_proposes:  # otherwise the learner's steps speak for no candidate
                share[self.ensemble.k] += 1.0 - accepted
        c = self.config
        if c.outcome_evidence == "error":
            evidence = error_log_likelihood(
                share, float(info["position_error_m"]), c.outcome_suited_m, c.outcome_unsuited_m
            )
        else:
            evidence = outcome_log_likelihood(
                share, bool(info["is_success"]), c.outcome_suited, c.outcome_unsuited
            )
        self.belief.add_log_likelihood(evidence)

    def _track_sigmas(self, residuals: np.ndarray, learner_residuals: torch.Tensor) -> None:
        """ρ's σ's: running RMS of the members' and the learner's one-step TD residuals."""
        decay = self.config.sigma_decay
        rms = np.sqrt((residuals**2).mean(axis=1))
        self.member_sigma = np.where(
            np.isnan(self.member_sigma), rms, np.sqrt(decay * self.member_sigma**2 + (1 - decay) * rms**2)
        )
        learner_rms = float(torch.sqrt((learner_residuals**2).mean()))
        self.learner_sigma = (
            learner_rms
            if math.isnan(self.learner_sigma)
            else math.sqrt(decay * self.learner_sigma**2 + (1 - decay) * learner_rms**2)
        )

    def _maybe_switch_prior(self) -> None:
        """Eq. 3: once, after `select_after` episodes, restart the learner from the prior β picks
        (with `restart_from_prior`)."""
        c = self.config
        if not c.restart_from_prior or len(self.priors) == 1 or len(self.episodes) + 1 != c.select_after:
            return
        best = select_prior(self.beta[: self.ensemble.k], self.config.select_threshold)
        if best is not None:
            buffer = self.learner.buffer
            self.learner = self._learner_from(self.priors[best])
            self.learner.buffer = buffer  # what was seen on this arm stays
            self.learner_prior = best

    # --- the loop --------------------------------------------------------------------------------
    def learn(
        self,
        env: gym.Env,
        episodes: int,
        callback: Callable[[BPM], None] | None = None,
        progress: bool = True,
    ) -> list[dict]:
        """Adapt for `episodes` more episodes on `env` (whatever faults it carries)."""
        c = self.config
        relabel = getattr(env.unwrapped, "relabel", None)
        self._attach_model(env)
        for _ in tqdm(range(episodes), disable=not progress, desc="bpm", unit="ep"):
            episode = len(self.episodes)
            obs, info = env.reset(seed=training_episode_seed(self.seed, episode))
            self.proposer = self.belief.sample(self.rng)
            transitions, flagged, accepted_flags, rhos, ret, info, model_actions = self._run_episode(env, obs)
            if relabel is not None:
                self.learner.add_hindsight(flagged, relabel, env.unwrapped.achieved_goal, self.rng)
            model_episode = None
            if self.model_critic is not None and self.model_proposing:
                # the model's action at each next state: its next decision, and at the last one its
                # answer to the final observation (the same target: no replanning)
                next_actions = [*model_actions[1:], self._model_policy(transitions[-1][3])]
                model_episode = ModelCritic.stack(transitions, next_actions)
                self.model_critic.learn(model_episode)
            if c.beta_update == "episode":
                self.fold_evidence(transitions, c.td_steps, model_episode)
            if c.outcome_evidence != "none":
                self.fold_outcome(accepted_flags, info)
            self._maybe_switch_prior()
            self.episodes.append(
                episode_record(
                    episode,
                    ret,
                    info,
                    steps=len(transitions),
                    accept_rate=float(np.mean(accepted_flags)),
                    rho_mean=float(np.mean(rhos)),
                    proposer=self.proposer,
                    beta=self.beta.tolist(),
                    sigma=self.belief.sigma,
                    learner_prior=self.learner_prior,
                )
            )
            logger.info(
                "bpm episode %d: proposer %s, accepted %.0f%%, %s, final error %.1f cm, beta %s",
                episode,
                self.proposer,
                100 * float(np.mean(accepted_flags)),
                "success" if info["is_success"] else "no success",
                100 * info["position_error_m"],
                np.round(self.beta, 2).tolist(),
            )
            release_free_memory()
            if callback is not None:
                callback(self)
        return self.episodes

    def _attach_model(self, env: gym.Env) -> None:
        """With `model_proposes`, the model candidate on this env's fault belief (a ReachEnv's)."""
        if not self.config.model_proposes:
            return
        if self._model_policy is not None and self._model_policy.env is env.unwrapped:
            return
        if getattr(env.unwrapped, "controller", None) is None:
            raise ValueError(
                f"BPMConfig.model_proposes needs an env with the QP controller's fault belief "
                f"(a ReachEnv); {type(env.unwrapped).__name__} has none"
            )
        self._model_policy = belief_reach(env)

    def _run_episode(self, env: gym.Env, obs: np.ndarray) -> tuple[list, list, list, list, float, dict, list]:
        """One episode of Algorithm 1's inner loop: propose, filter, explore, store (flagged), learn.
        Returns its transitions, flagged transitions, acceptance flags, ρ's, return, last info and the
        noise-free actions chosen (what the model candidate chose, when it acted)."""
        c = self.config
        transitions, flagged, accepted_flags, rhos, ret, done = [], [], [], [], 0.0, False
        chosen: list[np.ndarray] = []
        info: dict = {}
        while not done:
            if c.thompson == "step":
                self.proposer = self.belief.sample(self.rng)
            action, accepted, rho = self.decide(obs)
            chosen.append(action)
            action = np.clip(action + c.noise_sigma * self.rng.standard_normal(action.shape), -1, 1)
            next_obs, reward, terminated, truncated, info = env.step(action)
            self.learner.normalizer.update(torch.from_numpy(np.asarray(next_obs)))
            plain = self.model_proposing or (self.learner_proposing and c.own_episodes_plain)
            flag = OWN if plain else float(accepted)
            self.learner.buffer.add(obs, action, reward, next_obs, terminated, flag)
            transitions.append((obs, action, reward, next_obs, terminated))
            flagged.append((obs, action, next_obs, flag))
            accepted_flags.append(accepted)
            rhos.append(rho)
            if c.beta_update == "step":
                self.fold_evidence(transitions[-1:])
            obs, ret, done = next_obs, ret + reward, terminated or truncated
            self.steps += 1
            if self.steps >= c.learning_starts:
                self._update()
        return transitions, flagged, accepted_flags, rhos, ret, info, chosen

    # --- persistence ---------------------------------------------------------------------------
    def save(self, path) -> None:
        save_atomic(
            {
                "kind": KIND,
                "config": dict(self.config.__dict__),
                "seed": self.seed,
                "members": self.member_names,
                "learner_prior": self.learner_prior,
                "learner": self.learner.state_dict(with_buffer=False),
                "ensemble": self.ensemble.state_dict(),
                "belief": self.belief.state_dict(),
                "member_sigma": self.member_sigma.tolist(),
                "learner_sigma": self.learner_sigma,
                "model_critic": None if self.model_critic is None else self.model_critic.state_dict(),
                "episodes": self.episodes,
                "steps": self.steps,
            },
            path,
        )

    @classmethod
    def load(
        cls,
        path,
        prior: DDPG,
        library: Sequence[DDPG] = (),
        library_infos: Sequence[MemberInfo] | None = None,
    ) -> BPM:
        """A saved adaptation (with the same prior and library); one ValueError naming a missing or
        unknown field, or a library that differs from the saved one."""
        from dataclasses import fields

        state = load_checkpoint(path, KIND)
        missing = [
            k
            for k in ("config", "seed", "members", "learner", "ensemble", "belief", "episodes")
            if k not in state
        ]
        if missing:
            raise ValueError(f"BPM checkpoint {str(path)!r} lacks the field {missing[0]!r}")
        known = {f.name for f in fields(BPMConfig)}
        unknown = sorted(set(state["config"]) - known)
        if unknown:
            raise ValueError(f"BPM checkpoint {str(path)!r} has an unknown config field {unknown[0]!r}")
        agent = cls(prior, BPMConfig(**state["config"]), int(state["seed"]), library, library_infos)
        if list(state["members"]) != agent.member_names:
            raise ValueError(
                f"BPM checkpoint {str(path)!r} was made with members {state['members']}, "
                f"not {agent.member_names}"
            )
        agent.learner_prior = int(state["learner_prior"])
        agent.learner = agent._learner_from(agent.priors[agent.learner_prior])
        agent.learner.load_state_dict(state["learner"])
        agent.ensemble.load_state_dict(state["ensemble"])
        agent.belief.load_state_dict(state["belief"])
        agent.member_sigma = np.asarray(state["member_sigma"], dtype=np.float64)
        agent.learner_sigma = float(state["learner_sigma"])
        if agent.model_critic is not None:
            if state.get("model_critic") is None:
                raise ValueError(f"BPM checkpoint {str(path)!r} lacks the field 'model_critic'")
            agent.model_critic.load_state_dict(state["model_critic"])
        agent.episodes = list(state["episodes"])
        agent.steps = int(state.get("steps", 0))
        return agent
