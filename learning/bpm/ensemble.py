"""The behaviour ensemble {(π_k, Q_k)}: one member per prior (π0 and each library prior).

Member actors stay fixed; member critics learn during adaptation (Algorithm 1's ∇L_critic(φ)):
each is trained by TD on the adaptation buffer with its own actor's action at s', so that Q_k comes
to describe π_k on *this* arm. All K critics update in one stacked pass.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from bpm_control.learning.common.stacked import StackedNormalizer, stack_actors, stack_critics
from bpm_control.learning.ddpg.ddpg import DDPG


@dataclass(frozen=True)
class MemberInfo:
    name: str  # "pi0" or the library prior's name
    faults: str  # the fault the prior was trained on ("none" for π0)


class BehaviourEnsemble:
    """Stacked member networks: `residuals` feed β, `values` feed ρ, `actions` the bias target and the
    proposals, `update` trains the critics."""

    def __init__(
        self,
        priors: list[DDPG],
        infos: list[MemberInfo],
        gamma: float,
        critic_lr: float = 1e-3,
        tau: float = 0.005,
    ) -> None:
        if not priors or len(priors) != len(infos):
            raise ValueError("need one MemberInfo per prior, and at least one prior")
        shapes = {(p.obs_dim, p.act_dim) for p in priors}
        if len(shapes) != 1:
            raise ValueError(f"priors have different observation / action sizes: {sorted(shapes)}")
        self.infos = list(infos)
        self.gamma, self.tau = gamma, tau
        self.normalizer = StackedNormalizer([p.normalizer for p in priors])
        self.actors = stack_actors([p.actor for p in priors])
        for p in self.actors.parameters():
            p.requires_grad_(False)
        self.critics = stack_critics([p.critic for p in priors])
        self.critics_target = copy.deepcopy(self.critics)
        for p in self.critics_target.parameters():
            p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.critics.parameters(), lr=critic_lr)

    @property
    def k(self) -> int:
        return self.actors.k

    # --- evaluation ----------------------------------------------------------------------------
    @torch.no_grad()
    def actions(self, obs: torch.Tensor) -> torch.Tensor:
        """π_k(s) for every member: raw obs [B, n] → [K, B, act]."""
        return self.actors(self.normalizer(obs))

    @torch.no_grad()
    def values(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q_k(s, a_k): raw obs [B, n], actions [K, B, act] (or [B, act], the same for all) → [K, B]."""
        s = self.normalizer(obs)
        if actions.dim() == 2:
            actions = actions.expand(self.k, -1, -1)
        return self.critics(torch.cat([s, actions], -1))[..., 0]

    @torch.no_grad()
    def own_values(self, obs: torch.Tensor) -> torch.Tensor:
        """Q_k(s, π_k(s)) [K, B]."""
        s = self.normalizer(obs)
        return self.critics(torch.cat([s, self.actors(s)], -1))[..., 0]

    def _td_target(
        self, next_obs: torch.Tensor, rew: torch.Tensor, done: torch.Tensor, critics: torch.nn.Module
    ) -> torch.Tensor:
        s2 = self.normalizer(next_obs)
        q2 = critics(torch.cat([s2, self.actors(s2)], -1))[..., 0]
        return rew[:, 0] + self.gamma * (1.0 - done[:, 0]) * q2

    @torch.no_grad()
    def residuals(
        self,
        obs: torch.Tensor,
        act: torch.Tensor,
        rew: torch.Tensor,
        next_obs: torch.Tensor,
        done: torch.Tensor,
    ) -> torch.Tensor:
        """Bootstrapped TD residuals y_k − Q_k(s, a), y_k = r + γ·Q_k(s', π_k(s')): [K, B]."""
        return self._td_target(next_obs, rew, done, self.critics) - self.values(obs, act)

    @torch.no_grad()
    def n_step_residuals(
        self,
        obs: torch.Tensor,
        act: torch.Tensor,
        rew: torch.Tensor,
        next_obs: torch.Tensor,
        done: torch.Tensor,
        n: int,
    ) -> torch.Tensor:
        """Residuals against n-step bootstrapped targets along one episode (transitions in order):
        [K, T] (see `n_step_targets`). Over several steps the arm's response shows in the rewards,
        not only in the critic's smoothness from one 50 ms step to the next."""
        s2 = self.normalizer(next_obs)
        v_next = self.critics(torch.cat([s2, self.actors(s2)], -1))[..., 0] * (1.0 - done[:, 0])  # [K, T]
        return n_step_targets(rew[:, 0], v_next, self.gamma, n) - self.values(obs, act)

    # --- learning ------------------------------------------------------------------------------
    def update(self, batch: tuple[torch.Tensor, ...]) -> np.ndarray:
        """One TD step of all K critics on `batch` (targets from the target critics); returns each
        critic's mean squared residual."""
        obs, act, rew, next_obs, done = batch[:5]
        with torch.no_grad():
            target = self._td_target(next_obs, rew, done, self.critics_target)
        s = self.normalizer(obs)
        q = self.critics(torch.cat([s, act.expand(self.k, -1, -1)], -1))[..., 0]
        per_member = ((q - target) ** 2).mean(dim=1)
        self.optimizer.zero_grad()
        per_member.sum().backward()
        self.optimizer.step()
        with torch.no_grad():
            target_params = list(self.critics_target.parameters())
            torch._foreach_mul_(target_params, 1 - self.tau)
            torch._foreach_add_(target_params, list(self.critics.parameters()), alpha=self.tau)
        return per_member.detach().numpy().astype(np.float64)

    # --- persistence ---------------------------------------------------------------------------
    def state_dict(self) -> dict:
        return {
            "critics": self.critics.state_dict(),
            "critics_target": self.critics_target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.critics.load_state_dict(state["critics"])
        self.critics_target.load_state_dict(state["critics_target"])
        self.optimizer.load_state_dict(state["optimizer"])


def n_step_targets(rew: torch.Tensor, v_next: torch.Tensor, gamma: float, n: int) -> torch.Tensor:
    """y_kt = Σ_{i<m} γ^i r_{t+i} + γ^m·v_k(t+m−1), m = min(n, T − t), along one episode: rewards
    [T], each critic's value of the next state (0 past a terminal one) [K, T] → [K, T]."""
    T = rew.shape[0]
    targets = torch.empty_like(v_next)
    for t in range(T):
        m = min(n, T - t)
        discounts = gamma ** torch.arange(m, dtype=torch.float32)
        targets[:, t] = (discounts * rew[t : t + m]).sum() + gamma**m * v_next[:, t + m - 1]
    return targets
