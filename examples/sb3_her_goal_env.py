"""Stable-Baselines3's SAC with hindsight experience replay on `bpm_control/ReachGoal-v0`, as is.

    python examples/sb3_her_goal_env.py [--steps 20000] [--fault offset:3@45] [--eval-episodes 10]

The goal env's Dict observation and vectorised `compute_reward` are what SB3's HerReplayBuffer
expects; the QP safety layer runs under every action. Prints the success rate on fresh targets.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
from stable_baselines3 import SAC, HerReplayBuffer

import bpm_control.learning  # noqa: F401  (registers the env ids)


def main(argv: list[str] | None = None) -> float:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=20_000, help="env steps (default %(default)s)")
    parser.add_argument("--fault", default="none", help="fault spec (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed (default %(default)s)")
    parser.add_argument("--eval-episodes", type=int, default=10, help="fresh targets (default %(default)s)")
    parser.add_argument("--out", default=None, help="save the model here")
    args = parser.parse_args(argv)

    env = gym.make("bpm_control/ReachGoal-v0", faults=args.fault)
    model = SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=min(1000, args.steps // 2),
        seed=args.seed,
        verbose=0,
    )
    model.learn(total_timesteps=args.steps)
    if args.out:
        model.save(args.out)
    successes = []
    for episode in range(args.eval_episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        done, info = False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        successes.append(bool(info["is_success"]))
    rate = float(np.mean(successes))
    print(f"SAC + HER after {args.steps} steps: success {rate:.2f} on {args.eval_episodes} fresh targets")
    return rate


if __name__ == "__main__":
    main()
