"""The model candidate's own critic: how β judges the model by TD evidence like any other candidate.

The model candidate (`model_candidate.py`) has no network, so no prior critic describes it. Q_m
starts as a copy of π0's critic Q0 and learns by TD only on the transitions of the episodes the
model executed, bootstrapped with the model's own (noise-free) action at the next state, which is
known there because the model chose it:

    y_t = r_t + γ·Q_m'(s'_t, π_m(s'_t)),   L = mean (Q_m(s_t, a_t) − y_t)²   (Q_m' the target copy)

Its residuals for β are the n-step residuals of those same episodes (as every member's). On an
episode another candidate executed Q_m has nothing to say (π_m(s') was never computed there, and
its critic never saw such actions): that episode's TD evidence is taken to be neutral for the model
(`MemberBelief.update`'s `neutral`), so its β mass moves only with its own episodes and its outcomes.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from bpm_control.learning.bpm.ensemble import n_step_targets
from bpm_control.learning.ddpg.ddpg import DDPG


class ModelCritic:
    """Q_m: trained on the model's own transitions (each with the model's action at s')."""

    def __init__(self, prior: DDPG, lr: float, tau: float, batch_size: int, seed: int) -> None:
        self.gamma = prior.config.gamma
        self.normalizer = copy.deepcopy(prior.normalizer)  # Q0's input scale, fixed
        self.critic = copy.deepcopy(prior.critic).train()
        self.target = copy.deepcopy(prior.critic).eval()
        for p in self.target.parameters():
            p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.critic.parameters(), lr=lr)
        self.tau, self.batch_size = tau, batch_size
        self.rng = np.random.default_rng(seed)
        self.memory: list[torch.Tensor] = []  # obs, act, rew, next_obs, done, next_action (stacked)
        self.updates = 0

    def __len__(self) -> int:
        return 0 if not self.memory else int(self.memory[0].shape[0])

    @staticmethod
    def stack(transitions: list[tuple], next_actions: list[np.ndarray]) -> list[torch.Tensor]:
        """One model episode's (obs, action, reward, next_obs, terminated) tuples and the model's
        actions at each next state → tensors [T, ·]."""
        obs, act, rew, next_obs, done = zip(*transitions)
        as_t = lambda x: torch.as_tensor(np.asarray(x, dtype=np.float32))  # noqa: E731
        return [
            as_t(obs),
            as_t(act),
            as_t(rew)[:, None],
            as_t(next_obs),
            as_t(np.asarray(done, dtype=np.float32))[:, None],
            as_t(next_actions),
        ]

    @torch.no_grad()
    def residuals(self, episode: list[torch.Tensor], td_steps: int) -> np.ndarray:
        """n-step residuals of Q_m along one model episode (in order): [1, T]."""
        obs, act, rew, next_obs, done, next_act = episode
        s, s2 = self.normalizer(obs), self.normalizer(next_obs)
        v_next = (self.critic(s2, next_act) * (1 - done))[:, 0][None]
        targets = n_step_targets(rew[:, 0], v_next, self.gamma, td_steps)
        return (targets - self.critic(s, act)[:, 0][None]).numpy().astype(np.float64)

    def learn(self, episode: list[torch.Tensor]) -> None:
        """Add one model episode to Q_m's memory and take one TD step per transition in it."""
        joined = zip(self.memory, episode)
        self.memory = episode if not self.memory else [torch.cat([m, e]) for m, e in joined]
        for _ in range(int(episode[0].shape[0])):
            index = torch.as_tensor(self.rng.integers(0, len(self), min(self.batch_size, len(self))))
            obs, act, rew, next_obs, done, next_act = (m[index] for m in self.memory)
            with torch.no_grad():
                y = rew + self.gamma * (1 - done) * self.target(self.normalizer(next_obs), next_act)
            loss = ((self.critic(self.normalizer(obs), act) - y) ** 2).mean()
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
            with torch.no_grad():
                for p, t in zip(self.critic.parameters(), self.target.parameters()):
                    t.mul_(1 - self.tau).add_(p, alpha=self.tau)
            self.updates += 1

    def state_dict(self) -> dict:
        return {
            "critic": self.critic.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "memory": [m.clone() for m in self.memory],
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict) -> None:
        self.critic.load_state_dict(state["critic"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.memory = list(state["memory"])
        self.updates = int(state["updates"])
