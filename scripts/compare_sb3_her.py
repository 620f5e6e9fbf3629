"""Stable-Baselines3's SAC + HerReplayBuffer on `bpm_control/ReachGoal-v0` against our DDPG + HER on
`bpm_control/Reach-v0`, the same number of env steps from scratch; prints JSON with each one's
success on 20 fresh targets (the same targets for both)."""

from __future__ import annotations

import json
import sys
import time

import gymnasium as gym
import torch

import bpm_control.learning  # noqa: F401  (registers the envs)
from bpm_control.learning import DDPG, ReachEnv
from bpm_control.learning.common.seeds import evaluation_episode_seed

EVAL_TARGETS = 20


def success_rate(act, env, seed: int = 0) -> float:
    wins = 0
    for k in range(EVAL_TARGETS):
        obs, _ = env.reset(seed=evaluation_episode_seed(seed, k))
        done, info = False, {}
        while not done:
            obs, _, terminated, truncated, info = env.step(act(obs))
            done = terminated or truncated
        wins += bool(info["is_success"])
    return wins / EVAL_TARGETS


def main(steps: int = 20_000, seed: int = 0) -> dict:
    from stable_baselines3 import SAC, HerReplayBuffer

    torch.set_num_threads(1)
    out = {"steps": steps, "seed": seed, "eval_targets": EVAL_TARGETS}
    t = time.perf_counter()
    goal_env = gym.make("bpm_control/ReachGoal-v0")
    sac = SAC(
        "MultiInputPolicy",
        goal_env,
        replay_buffer_class=HerReplayBuffer,
        seed=seed,
        verbose=0,
        learning_starts=1_000,
    )
    sac.learn(steps)
    out["sb3_sac_her"] = {
        "success": success_rate(
            lambda o: sac.predict(o, deterministic=True)[0],
            gym.make("bpm_control/ReachGoal-v0", terminate_on_success=True),
        ),
        "wall_s": time.perf_counter() - t,
    }
    t = time.perf_counter()
    env = ReachEnv()
    ddpg = DDPG(env.observation_space.shape[0], env.action_space.shape[0], seed=seed)
    ddpg.learn(env, steps, progress=False)
    out["ours_ddpg_her"] = {"success": success_rate(ddpg.act, ReachEnv()), "wall_s": time.perf_counter() - t}
    return out


if __name__ == "__main__":
    print(json.dumps(main(*(int(a) for a in sys.argv[1:])), indent=1))
