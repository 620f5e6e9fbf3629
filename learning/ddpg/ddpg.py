"""DDPG (Lillicrap et al. 2016), readable top to bottom: actor, critic, targets, replay, noise.

With an env that can relabel goals (ReachEnv.relabel), transitions are also stored with hindsight
goals (HER, Andrychowicz et al. 2017, the 'future' strategy) — DDPG+HER as in that paper.
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from bpm_control.learning.common.checkpoint import load_checkpoint, save_atomic
from bpm_control.learning.common.episodes import episode_record
from bpm_control.learning.common.memory import release_free_memory
from bpm_control.learning.common.networks import Actor, Critic, Normalizer
from bpm_control.learning.common.replay_buffer import ReplayBuffer
from bpm_control.learning.common.seeds import training_episode_seed

logger = logging.getLogger(__name__)

KIND = "bpm_control.ddpg"


@dataclass
class DDPGConfig:
    hidden: tuple[int, ...] = (256, 256)
    actor_lr: float = 3e-4
    critic_lr: float = 1e-3
    gamma: float = 0.98
    tau: float = 0.005
    batch_size: int = 256
    buffer_size: int = 500_000
    learning_starts: int = 2_000
    random_warmup: bool = True  # act uniformly at random before learning_starts (off when fine-tuning)
    noise: str = "gaussian"  # or "ou"
    noise_sigma: float = 0.2
    ou_theta: float = 0.15
    batch_norm: bool = False
    weight_decay: float = 0.0
    action_l2: float = 0.0  # penalty on the squared actions (DDPG+HER uses 1 with rewards in [-1, 0])
    her_k: int = 4  # hindsight goals per transition ("future" strategy) when the env can relabel
    ensemble_size: int = 5  # behaviour-ensemble snapshots kept from the last part of training
    ensemble_from: float = 0.6  # snapshots at evenly spaced fractions of the steps in [from, 1]


@dataclass
class TrainingState:
    steps: int = 0
    episodes: list[dict] = field(default_factory=list)  # one record per finished episode
    ensemble: list[dict] = field(default_factory=list)  # {"actor": ..., "critic": ..., "step": n}
    settings: dict = field(default_factory=dict)  # what the run was started with (checked on resume)


class DDPG:
    """Deterministic actor-critic with target networks; seeded, checkpointable, resumable."""

    def __init__(self, obs_dim: int, act_dim: int, config: DDPGConfig | None = None, seed: int = 0) -> None:
        self.config = config or DDPGConfig()
        self.obs_dim, self.act_dim, self.seed = obs_dim, act_dim, seed
        c = self.config
        self.normalizer = Normalizer(obs_dim)
        with torch.random.fork_rng(devices=[]):  # seeded initial weights, torch's global stream untouched
            torch.manual_seed(seed)
            self.actor = Actor(obs_dim, act_dim, c.hidden, c.batch_norm)
            self.critic = Critic(obs_dim, act_dim, c.hidden, c.batch_norm)
        self.actor_target, self.critic_target = copy.deepcopy(self.actor), copy.deepcopy(self.critic)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=c.actor_lr)
        self.critic_opt = torch.optim.Adam(
            self.critic.parameters(), lr=c.critic_lr, weight_decay=c.weight_decay
        )
        self.buffer = ReplayBuffer(obs_dim, act_dim, c.buffer_size)
        self.rng = np.random.default_rng(seed)
        self.state = TrainingState()
        self._ou = np.zeros(act_dim)
        self.last_episode: list[tuple] = []  # (obs, action, reward, next_obs, terminated) of the last episode
        self._eval()

    @classmethod
    def warm_start(cls, prior: DDPG, seed: int = 0, **config_changes: object) -> DDPG:
        """A new learner that starts from `prior`'s networks and normaliser (not its buffer, optimiser
        state or history), with `config_changes` applied to its configuration."""
        config = DDPGConfig(**{**asdict(prior.config), **config_changes})
        agent = cls(prior.obs_dim, prior.act_dim, config, seed)
        agent.load_state_dict(prior.state_dict(with_buffer=False))
        agent.state = TrainingState()
        return agent

    # --- acting --------------------------------------------------------------------------------
    def act(self, obs: np.ndarray, explore: bool = False) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != (self.obs_dim,):
            raise ValueError(f"observation must have shape ({self.obs_dim},), got {obs.shape}")
        if not np.isfinite(obs).all():
            raise ValueError("observation contains NaN or inf")
        with torch.no_grad():
            a = self.actor(self.normalizer(torch.from_numpy(obs)[None]))[0].numpy().astype(np.float64)
        if explore:
            a = np.clip(a + self._noise(), -1.0, 1.0)
        return a

    def _noise(self) -> np.ndarray:
        c = self.config
        if c.noise == "ou":
            self._ou += -c.ou_theta * self._ou + c.noise_sigma * self.rng.standard_normal(self.act_dim)
            return self._ou.copy()
        return c.noise_sigma * self.rng.standard_normal(self.act_dim)

    # --- learning ------------------------------------------------------------------------------
    def update(
        self,
        batch: tuple[torch.Tensor, ...] | None = None,
        actor_extra: Callable[[torch.Tensor, torch.Tensor, tuple], torch.Tensor] | None = None,
        bootstrap: Callable[[torch.Tensor, torch.Tensor, tuple], torch.Tensor] | None = None,
    ) -> dict[str, float]:
        """One gradient step of critic and actor on a replay batch, then Polyak-average the targets.

        `actor_extra(s_normalised, π(s), batch)` adds a term to the actor loss (BPM's bias);
        `bootstrap(Q'(s', π'(s')), s'_normalised, batch)` replaces the bootstrapped value in the
        critic's target (BPM's rejected branch, V(s) ← Q0).
        """
        c = self.config
        batch = batch or self.buffer.sample(c.batch_size, self.rng)
        obs, act, rew, next_obs, done = batch[:5]
        s, s2 = self.normalizer(obs), self.normalizer(next_obs)
        self._train()
        with torch.no_grad():
            next_value = self.critic_target(s2, self.actor_target(s2))
            if bootstrap is not None:
                next_value = bootstrap(next_value, s2, batch)
            target = rew + c.gamma * (1.0 - done) * next_value
        critic_loss = F.mse_loss(self.critic(s, act), target)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        pi = self.actor(s)
        actor_loss = -self.critic(s, pi).mean() + c.action_l2 * (pi**2).mean()
        if actor_extra is not None:
            actor_loss = actor_loss + actor_extra(s, pi, batch)
        self.actor_opt.zero_grad()
        actor_loss.backward()
        self.actor_opt.step()
        self._eval()
        with torch.no_grad():
            for net, tgt in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
                target_params = list(tgt.parameters())
                torch._foreach_mul_(target_params, 1 - c.tau)
                torch._foreach_add_(target_params, list(net.parameters()), alpha=c.tau)
        return {"critic_loss": float(critic_loss.detach()), "actor_loss": float(actor_loss.detach())}

    def learn(
        self,
        env: gym.Env,
        total_steps: int | None = None,
        callback: Callable[[DDPG], None] | None = None,
        progress: bool = True,
        episodes: int | None = None,
    ) -> TrainingState:
        """Train until `total_steps` env steps in all (resumes from `self.state`), or for `episodes`
        more episodes. Episodes run whole; `callback(self)` runs after each one (checkpoints go there).
        """
        c = self.config
        if (total_steps is None) == (episodes is None):
            raise ValueError("give exactly one of total_steps and episodes")
        relabel = getattr(env.unwrapped, "relabel", None) if c.her_k > 0 else None
        last_episode = None if episodes is None else len(self.state.episodes) + episodes
        snapshot_steps = self._snapshot_steps(total_steps) if total_steps else []
        bar = tqdm(
            total=total_steps or episodes,
            initial=self.state.steps if total_steps else 0,
            disable=not progress,
            desc="ddpg",
            unit="step" if total_steps else "ep",
        )
        while (self.state.steps < total_steps) if total_steps else (len(self.state.episodes) < last_episode):
            self._run_episode(env, relabel, snapshot_steps, bar if total_steps else None)
            if not total_steps:
                bar.update(1)
            recent = self.state.episodes[-50:]
            bar.set_postfix(
                success=f"{np.mean([e['success'] for e in recent]):.2f}",
                err_cm=f"{100 * np.median([e['position_error_m'] for e in recent]):.1f}",
            )
            release_free_memory()
            if callback is not None:
                callback(self)
        bar.close()
        return self.state

    def _run_episode(
        self, env: gym.Env, relabel: Callable | None, snapshot_steps: list[int], step_bar: tqdm | None
    ) -> None:
        """One exploring episode: every step stored and learnt from, the ensemble's snapshots taken
        when due, hindsight goals added at its end, its record appended."""
        c = self.config
        episode = len(self.state.episodes)
        obs, info = env.reset(seed=training_episode_seed(self.seed, episode))
        self._ou[:] = 0.0
        ret, done, length = 0.0, False, 0
        loss_sums, updates = {"critic_loss": 0.0, "actor_loss": 0.0}, 0
        transitions = []
        self.last_episode = []
        while not done:
            if c.random_warmup and self.state.steps < c.learning_starts:
                action = self.rng.uniform(-1.0, 1.0, self.act_dim)
            else:
                action = self.act(obs, explore=True)
            next_obs, reward, terminated, truncated, info = env.step(action)
            self.normalizer.update(torch.from_numpy(next_obs))
            self.buffer.add(obs, action, reward, next_obs, terminated)
            transitions.append((obs, action, next_obs, 0.0))
            self.last_episode.append((obs, action, reward, next_obs, terminated))
            obs, ret, length = next_obs, ret + reward, length + 1
            done = terminated or truncated
            self.state.steps += 1
            if step_bar is not None:
                step_bar.update(1)
            if self.state.steps >= c.learning_starts:
                for name, value in self.update().items():
                    loss_sums[name] += value
                updates += 1
            due = snapshot_steps and self.state.steps >= snapshot_steps[0]
            if due and len(self.state.ensemble) < c.ensemble_size:
                self.state.ensemble.append(self._snapshot())
                snapshot_steps.pop(0)
        if relabel is not None:
            self.add_hindsight(transitions, relabel, env.unwrapped.achieved_goal)
        losses = {name: total / updates for name, total in loss_sums.items()} if updates else {}
        self.state.episodes.append(episode_record(episode, ret, info, steps=length, **losses))
        logger.debug(
            "ddpg episode %d: return %.2f, %s, final error %.1f cm, %d env steps in all",
            episode,
            ret,
            "success" if info["is_success"] else "no success",
            100 * info["position_error_m"],
            self.state.steps,
        )

    def add_hindsight(
        self,
        transitions: list,
        relabel: Callable,
        achieved_goal: Callable,
        rng: np.random.Generator | None = None,
    ) -> None:
        """HER 'future' strategy: each (obs, action, next_obs, flag) again with goals the episode
        reached later (the flag, BPM's accept mark, is kept)."""
        rng = self.rng if rng is None else rng
        n = len(transitions)
        for t, (obs, action, next_obs, flag) in enumerate(transitions):
            for future in rng.integers(t, n, self.config.her_k):
                o, o2, r, terminated = relabel(obs, next_obs, achieved_goal(transitions[future][2]))
                self.buffer.add(o, action, r, o2, terminated, flag)

    def _snapshot_steps(self, total_steps: int) -> list[int]:
        c = self.config
        fractions = np.linspace(c.ensemble_from, 1.0, c.ensemble_size) if c.ensemble_size else []
        return [int(f * total_steps) for f in fractions][len(self.state.ensemble) :]

    def _snapshot(self) -> dict:
        return {
            "actor": copy.deepcopy(self.actor.state_dict()),
            "critic": copy.deepcopy(self.critic.state_dict()),
            "step": self.state.steps,
        }

    def _train(self) -> None:
        self.actor.train()
        self.critic.train()

    def _eval(self) -> None:
        for net in (self.actor, self.critic, self.actor_target, self.critic_target):
            net.eval()

    # --- persistence ---------------------------------------------------------------------------
    def state_dict(self, with_buffer: bool = True) -> dict:
        out = {
            "kind": KIND,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "seed": self.seed,
            "config": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self.config).items()},
            "normalizer": self.normalizer.state_dict(),
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "training": {
                "steps": self.state.steps,
                "episodes": self.state.episodes,
                "ensemble": self.state.ensemble,
                "settings": self.state.settings,
            },
        }
        if with_buffer:
            out["actor_opt"] = self.actor_opt.state_dict()
            out["critic_opt"] = self.critic_opt.state_dict()
            out["buffer"] = self.buffer.state_dict()
            out["rng"] = _rng_to_tensors(self.rng.bit_generator.state)
            out["ou"] = torch.from_numpy(self._ou.copy())
        return out

    def save(self, path: str | Path, with_buffer: bool = True) -> None:
        """Write a checkpoint atomically (with replay buffer and optimiser state unless told not to)."""
        save_atomic(self.state_dict(with_buffer), path)

    @classmethod
    def load(cls, path: str | Path, sha256: str | None = None) -> DDPG:
        """A saved agent; `sha256` is the expected digest of a file written without a checksum header."""
        state = load_checkpoint(path, KIND, sha256)
        try:
            config = DDPGConfig(**{k: tuple(v) if k == "hidden" else v for k, v in state["config"].items()})
            agent = cls(int(state["obs_dim"]), int(state["act_dim"]), config, int(state["seed"]))
            agent.load_state_dict(state)
        except (KeyError, RuntimeError, TypeError) as exc:
            raise ValueError(f"checkpoint {str(path)!r} does not match this DDPG: {exc}") from exc
        return agent

    def load_state_dict(self, state: dict) -> None:
        self.normalizer.load_state_dict(state["normalizer"])
        for name in ("actor", "critic", "actor_target", "critic_target"):
            getattr(self, name).load_state_dict(state[name])
        t = state["training"]
        self.state = TrainingState(
            int(t["steps"]), list(t["episodes"]), list(t["ensemble"]), dict(t.get("settings", {}))
        )
        if "buffer" in state:
            self.actor_opt.load_state_dict(state["actor_opt"])
            self.critic_opt.load_state_dict(state["critic_opt"])
            self.buffer.load_state_dict(state["buffer"])
            self.rng.bit_generator.state = _rng_from_tensors(state["rng"])
            self._ou = state["ou"].numpy().copy()
        self._eval()


def _rng_to_tensors(state: dict) -> dict:
    """numpy's PCG64 state holds 128-bit ints; weights_only loading takes them as decimal strings."""
    inner = state["state"]
    return {
        "bit_generator": state["bit_generator"],
        "state": str(inner["state"]),
        "inc": str(inner["inc"]),
        "has_uint32": int(state["has_uint32"]),
        "uinteger": int(state["uinteger"]),
    }


def _rng_from_tensors(saved: dict) -> dict:
    return {
        "bit_generator": saved["bit_generator"],
        "state": {"state": int(saved["state"]), "inc": int(saved["inc"])},
        "has_uint32": int(saved["has_uint32"]),
        "uinteger": int(saved["uinteger"]),
    }
