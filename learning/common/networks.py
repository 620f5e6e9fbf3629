"""Actor and critic MLPs, and a running observation normaliser."""

from __future__ import annotations

import torch
from torch import nn


def mlp(sizes: list[int], batch_norm: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(sizes) - 2):
        layers.append(nn.Linear(sizes[i], sizes[i + 1]))
        if batch_norm:
            layers.append(nn.BatchNorm1d(sizes[i + 1]))
        layers.append(nn.ReLU())
    layers.append(nn.Linear(sizes[-2], sizes[-1]))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy a = tanh(f(s)) in [-1, 1]^act_dim."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch_norm: bool = False) -> None:
        super().__init__()
        self.net = mlp([obs_dim, *hidden, act_dim], batch_norm)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Q(s, a)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], batch_norm: bool = False) -> None:
        super().__init__()
        self.net = mlp([obs_dim + act_dim, *hidden, 1], batch_norm)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act], dim=-1))


class Normalizer(nn.Module):
    """Running mean / std of observations (Welford), applied as clip((s − μ)/σ, ±5)."""

    def __init__(self, dim: int, clip: float = 5.0) -> None:
        super().__init__()
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(dim, dtype=torch.float64))
        self.clip = clip

    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, self.mean.shape[0]).to(torch.float64)
        n = x.shape[0]
        total = self.count + n
        delta = x.mean(0) - self.mean
        self.mean += delta * n / total
        self.m2 += ((x - x.mean(0)) ** 2).sum(0) + delta**2 * self.count * n / total
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        std = torch.sqrt(self.m2 / torch.clamp(self.count, min=1.0) + 1e-4)
        return torch.clamp((x - self.mean.float()) / std.float(), -self.clip, self.clip)
