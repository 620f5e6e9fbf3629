"""K same-shaped MLPs evaluated (and trained) in one batched pass: BPM's member actors and critics.

torch.func.stack_module_state + vmap does the same; a batched matmul (torch.baddbmm) keeps the
parameters plain tensors that an optimiser, Polyak averaging and a checkpoint handle directly.
"""

from __future__ import annotations

import torch
from torch import nn

from bpm_control.learning.common.networks import Actor, Critic, Normalizer


def _linears(net: nn.Module) -> list[nn.Linear]:
    layers = [m for m in net.modules() if isinstance(m, nn.Linear)]
    if any(isinstance(m, nn.BatchNorm1d) for m in net.modules()):
        raise ValueError("stacked networks take MLPs without batch norm")
    return layers


class StackedMLP(nn.Module):
    """K ReLU MLPs with the same layer sizes: x [K, B, in] → [K, B, out]."""

    def __init__(self, nets: list[nn.Module], tanh_output: bool = False) -> None:
        super().__init__()
        layers = [_linears(n) for n in nets]
        if len({tuple((lin.in_features, lin.out_features) for lin in ls) for ls in layers}) != 1:
            raise ValueError("stacked networks must all have the same layer sizes")
        self.weights = nn.ParameterList(
            [
                nn.Parameter(torch.stack([ls[i].weight.detach().T for ls in layers]).clone())
                for i in range(len(layers[0]))
            ]
        )
        self.biases = nn.ParameterList(
            [
                nn.Parameter(torch.stack([ls[i].bias.detach()[None] for ls in layers]).clone())
                for i in range(len(layers[0]))
            ]
        )
        self.tanh_output = tanh_output

    @property
    def k(self) -> int:
        return self.weights[0].shape[0]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(b, x, w)
            if i < last:
                x = torch.relu(x)
        return torch.tanh(x) if self.tanh_output else x


class StackedNormalizer(nn.Module):
    """K frozen observation normalisers (each member keeps its own statistics): raw [B, n] or
    [K, B, n] → normalised [K, B, n]."""

    def __init__(self, normalizers: list[Normalizer]) -> None:
        super().__init__()
        means, stds = [], []
        for n in normalizers:
            means.append(n.mean.float())
            stds.append(torch.sqrt(n.m2 / torch.clamp(n.count, min=1.0) + 1e-4).float())
        self.register_buffer("mean", torch.stack(means)[:, None])
        self.register_buffer("std", torch.stack(stds)[:, None])
        self.clip = normalizers[0].clip

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == 2:
            x = x[None]
        return torch.clamp((x - self.mean) / self.std, -self.clip, self.clip)


def stack_actors(actors: list[Actor]) -> StackedMLP:
    return StackedMLP(actors, tanh_output=True)


def stack_critics(critics: list[Critic]) -> StackedMLP:
    return StackedMLP(critics)
