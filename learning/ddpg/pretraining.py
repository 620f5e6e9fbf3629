"""Pretraining π0 on the healthy arm: resumable DDPG runs that also keep the behaviour ensemble."""

from __future__ import annotations

import hashlib
from dataclasses import asdict
from pathlib import Path

from bpm_control.learning.common import interrupts
from bpm_control.learning.common.files import remove_stale_temporaries
from bpm_control.learning.common.scalars import Scalars
from bpm_control.learning.ddpg.ddpg import DDPG, DDPGConfig
from bpm_control.learning.tasks.reach_env import ReachEnv

# a faulted prior starts from π0: no random warm-up, a short start (BPM's ensemble holds one member per prior)
PRIOR_CHANGES = {"learning_starts": 200, "random_warmup": False, "ensemble_size": 0, "noise_sigma": 0.1}


def checkpoint_path(out: Path) -> Path:
    """Where the full training state (replay buffer, optimisers, RNGs) of `out` lives."""
    return out.with_name(out.stem + ".train.pt")


def policy_digest(agent: DDPG) -> str:
    """A short digest of a policy's actor weights and observation statistics (its identity)."""
    h = hashlib.sha256()
    for tensor in [*agent.actor.state_dict().values(), *agent.normalizer.state_dict().values()]:
        h.update(tensor.detach().cpu().numpy().tobytes())
    return h.hexdigest()[:16]


def run_settings(
    seed: int, faults: str | None, init: DDPG | None, config: DDPGConfig | None, env_kwargs: dict | None
) -> dict:
    """What a pretraining run is started with; a resume must match every field."""
    return {
        "seed": int(seed),
        "faults": str(faults or ""),
        "init": policy_digest(init) if init is not None else "",
        "config": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
        if config
        else {},
        "env": {k: v for k, v in sorted((env_kwargs or {}).items())},
    }


def pretrain(
    out: str | Path,
    steps: int,
    seed: int = 0,
    checkpoint_every: int = 25,
    config: DDPGConfig | None = None,
    env_kwargs: dict | None = None,
    progress: bool = True,
    faults: str | None = None,
    init: str | Path | DDPG | None = None,
    force_new: bool = False,
    scalars: Scalars | None = None,
) -> DDPG:
    """Train DDPG for `steps` env steps on the healthy arm and write the policy to `out`.

    The full state is checkpointed every `checkpoint_every` episodes next to `out`; rerunning the
    same command resumes from it. Episode resets are seeded by the episode index, and the agent's
    RNGs are in the checkpoint, so a resumed run repeats exactly what an unbroken one would do.
    With `faults` the arm is faulted (a prior for BPM's library); with `init` the run
    starts from that policy (e.g. π0) instead of from scratch, without random warm-up.
    A checkpoint made with other settings (seed, faults, init policy, config, env) is refused,
    naming the fields that differ; `force_new` discards it and starts over. A stop requested through
    `interrupts.stop_requests` checkpoints after the episode in progress and raises Interrupted.
    `scalars` receives each episode's return, success, final errors and mean losses (TensorBoard),
    at its env step.
    """
    out = Path(out)
    env = ReachEnv(faults=faults, **(env_kwargs or {}))
    ckpt = checkpoint_path(out)
    for path in (ckpt, out):  # half-written checkpoints of a killed run
        remove_stale_temporaries(path)
    init_agent = DDPG.load(init) if init is not None and not isinstance(init, DDPG) else init
    settings = run_settings(seed, faults, init_agent, config, env_kwargs)
    if ckpt.exists() and force_new:
        ckpt.unlink()
    agent = _resumed_or_new(ckpt, settings, env, init_agent, config, seed)
    agent.state.settings = settings

    def save_periodically(a: DDPG) -> None:
        if scalars is not None:
            last = a.state.episodes[-1]
            scalars.record("pretrain", {k: v for k, v in last.items() if k != "episode"}, a.state.steps)
        stop = interrupts.requested()
        if stop is not None or len(a.state.episodes) % checkpoint_every == 0:
            a.save(ckpt)
        if stop is not None:  # between episodes: the resume repeats what an unbroken run would do
            raise interrupts.Interrupted(
                stop,
                f"{len(a.state.episodes)} episodes ({a.state.steps} of {steps} steps) checkpointed in {ckpt}",
            )

    agent.learn(env, steps, callback=save_periodically, progress=progress)
    agent.save(ckpt)
    agent.save(out, with_buffer=False)
    return agent


def _resumed_or_new(
    ckpt: Path,
    settings: dict,
    env: ReachEnv,
    init_agent: DDPG | None,
    config: DDPGConfig | None,
    seed: int,
) -> DDPG:
    """The checkpointed agent (refused, naming the fields, if it was started with other settings),
    else one warm-started from `init_agent`, else a fresh one."""
    if ckpt.exists():
        agent = DDPG.load(ckpt)
        differing = [k for k in settings if agent.state.settings.get(k) != settings[k]]
        if differing:
            was = ", ".join(f"{k}={agent.state.settings.get(k, 'not recorded')!r}" for k in differing)
            now = ", ".join(f"{k}={settings[k]!r}" for k in differing)
            raise ValueError(
                f"{str(ckpt)!r} was started with {was}, not {now}; "
                "rerun with the same settings to resume, or start over (--force-new)"
            )
        return agent
    if init_agent is not None:
        changes = asdict(config) if config is not None else PRIOR_CHANGES
        return DDPG.warm_start(init_agent, seed, **changes)
    return DDPG(env.observation_space.shape[0], env.action_space.shape[0], config, seed)
