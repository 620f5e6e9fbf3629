"""Pretraining π0 on the healthy arm: resumable DDPG runs that also keep the behaviour ensemble."""
from __future__ import annotations

from pathlib import Path

import torch

from bpm_control.learning.ddpg import DDPG, DDPGConfig
from bpm_control.learning.reach_env import ReachEnv


def checkpoint_path(out: Path) -> Path:
    """Where the full training state (replay buffer, optimisers, RNGs) of `out` lives."""
    return out.with_name(out.stem + ".train.pt")


def pretrain(
    out: str | Path,
    steps: int,
    seed: int = 0,
    checkpoint_every: int = 25,
    config: DDPGConfig | None = None,
    env_kwargs: dict | None = None,
    progress: bool = True,
) -> DDPG:
    """Train DDPG for `steps` env steps on the healthy arm and write the policy to `out`.

    The full state is checkpointed every `checkpoint_every` episodes next to `out`; rerunning the
    same command resumes from it. Episode resets are seeded by the episode index, and the agent's
    RNGs are in the checkpoint, so a resumed run repeats exactly what an unbroken one would do.
    """
    out = Path(out)
    torch.set_num_threads(1)
    env = ReachEnv(**(env_kwargs or {}))
    ckpt = checkpoint_path(out)
    if ckpt.exists():
        agent = DDPG.load(ckpt)
        if agent.seed != seed:
            raise ValueError(f"{str(ckpt)!r} was started with seed {agent.seed}, not {seed}; remove it to restart")
    else:
        agent = DDPG(env.observation_space.shape[0], env.action_space.shape[0], config, seed)

    def save_periodically(a: DDPG) -> None:
        if len(a.state.episodes) % checkpoint_every == 0:
            a.save(ckpt)

    agent.learn(env, steps, callback=save_periodically, progress=progress)
    agent.save(ckpt)
    agent.save(out, with_buffer=False)
    return agent
