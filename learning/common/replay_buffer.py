"""A fixed-size numpy replay buffer (transitions s, a, r, s', terminated, and a per-transition flag
that BPM uses to mark states where a proposal was accepted)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch


class Batch(NamedTuple):
    """A sampled minibatch, one row per transition (a tuple: it also unpacks in this order)."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    flag: torch.Tensor  # BPM: whether the state's proposal was accepted (1), rejected (0) or its own (−1)


class ReplayBuffer:
    def __init__(self, obs_dim: int, act_dim: int, capacity: int) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), np.float32)
        self.act = np.zeros((self.capacity, act_dim), np.float32)
        self.rew = np.zeros((self.capacity, 1), np.float32)
        self.done = np.zeros((self.capacity, 1), np.float32)
        self.flag = np.zeros((self.capacity, 1), np.float32)
        self.size = 0
        self.pos = 0

    def add(
        self,
        obs: np.ndarray,
        act: np.ndarray,
        rew: float,
        next_obs: np.ndarray,
        terminated: bool,
        flag: float = 0.0,
    ) -> None:
        i = self.pos
        self.obs[i], self.act[i], self.rew[i], self.next_obs[i], self.done[i] = (
            obs,
            act,
            rew,
            next_obs,
            terminated,
        )
        self.flag[i] = flag
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        idx = rng.integers(0, self.size, batch_size)
        return Batch(
            *(
                torch.from_numpy(x[idx])
                for x in (self.obs, self.act, self.rew, self.next_obs, self.done, self.flag)
            )
        )

    def state_dict(self) -> dict:
        n = self.size
        return {
            "capacity": self.capacity,
            "size": n,
            "pos": self.pos,
            **{
                k: torch.from_numpy(getattr(self, k)[:n].copy())
                for k in ("obs", "next_obs", "act", "rew", "done", "flag")
            },
        }

    def load_state_dict(self, state: dict) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"replay capacity {state['capacity']} in checkpoint, {self.capacity} configured")
        n = int(state["size"])
        for k in ("obs", "next_obs", "act", "rew", "done", "flag"):
            if k in state:  # checkpoints written before the flag column have none
                getattr(self, k)[:n] = state[k].numpy()
        self.size, self.pos = n, int(state["pos"])
