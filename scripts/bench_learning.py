"""Learner throughput and the SB3 peer check (a benchmark script, prints JSON; not a test).

    python scripts/bench_learning.py --steps 5000 [--eval 50]

Measures env steps/s (random actions) on one core, then trains our DDPG and Stable-Baselines3's
DDPG for the same number of steps on the healthy reach env (same batch size, buffer, learning
start, noise, network size) and reports wall time, the ratio, and greedy success on fresh targets.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from bpm_control.learning import DDPG, DDPGConfig, ReachEnv, evaluate


def env_throughput(steps: int) -> float:
    env = ReachEnv(seed=0)
    rng = np.random.default_rng(0)
    t, n = time.perf_counter(), 0
    env.reset(seed=0)
    while n < steps:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 8))
        n += 1
        if terminated or truncated:
            env.reset()
    return n / (time.perf_counter() - t)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--eval", type=int, default=50)
    args = parser.parse_args()
    torch.set_num_threads(1)
    report: dict = {"env_steps_per_s": env_throughput(2000)}

    config = DDPGConfig(learning_starts=1000, ensemble_size=0)
    env = ReachEnv()
    agent = DDPG(21, 8, config, seed=0)
    t = time.perf_counter()
    agent.learn(env, args.steps, progress=False)
    ours_wall = time.perf_counter() - t
    ours = evaluate(agent.act, ReachEnv(), args.eval, seed=1)

    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.noise import NormalActionNoise

    env = ReachEnv()
    model = SB3DDPG(
        "MlpPolicy",
        env,
        learning_starts=1000,
        batch_size=config.batch_size,
        buffer_size=config.buffer_size,
        gamma=config.gamma,
        tau=config.tau,
        policy_kwargs={"net_arch": list(config.hidden)},
        action_noise=NormalActionNoise(np.zeros(8), config.noise_sigma * np.ones(8)),
        seed=0,
        verbose=0,
    )
    t = time.perf_counter()
    model.learn(args.steps)
    sb3_wall = time.perf_counter() - t
    sb3 = evaluate(lambda o: model.predict(o, deterministic=True)[0], ReachEnv(), args.eval, seed=1)
    report.update(
        {
            "steps": args.steps,
            "ours": {
                "wall_s": ours_wall,
                "success_rate": ours["success_rate"],
                "median_error_m": ours["median_position_error_m"],
            },
            "sb3": {
                "wall_s": sb3_wall,
                "success_rate": sb3["success_rate"],
                "median_error_m": sb3["median_position_error_m"],
            },
            "wall_ratio_ours_over_sb3": ours_wall / sb3_wall,
        }
    )
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
