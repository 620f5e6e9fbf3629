"""The emulated Dynamixel bus (servo motion model: each loop on its link's inertia — or, with
`--emulator lag`, a first-order lag — per-model speed limit, droop under the arm's weight) against
DART's servo plant on the same 20 reach targets; JSON on stdout.

Two comparisons, each with the final hand positions and how many end within 2 cm of each other:

- "tracked": each target's joint angles (fault-free IK, hand pointing down) tracked through the
  same QP layer with leading set-points for `SETTLE_S`: the plants' motion and their droop under
  load, with nothing else in the loop;
- "pi0": π0's reach episode (stopped at its first success, as the env does), the hand as each
  plant's pose source sees it. A stopped episode ends anywhere in the 2 cm success ball, so two
  plants that both succeed may still end up to 4 cm apart: the policy's variation, not the plants'.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from dynamixel_emulator import paper_arm_bus  # noqa: E402

from bpm_control.controllers.ik import FaultAwareIK  # noqa: E402
from bpm_control.hardware import DynamixelPlant  # noqa: E402
from bpm_control.learning import load_pretrained  # noqa: E402
from bpm_control.learning.tasks.reach_env import ReachEnv  # noqa: E402
from bpm_control.models import HOME, FaultSet  # noqa: E402

AGREE_M = 0.02
SETTLE_S = 2.0
SEEDS = range(100, 120)


def pi0_finals(env: ReachEnv, agent, seeds) -> tuple[list, list]:
    hands, errors = [], []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        done, info = False, {}
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            done = terminated or truncated
        hands.append(env.hand_pose()[0].tolist())
        errors.append(info["position_error_m"])
    return hands, errors


def tracked_finals(env: ReachEnv, seeds) -> list:
    ik, hands = FaultAwareIK(env.arm, orientation_weight=0.05), []
    for seed in seeds:
        env.reset(seed=seed)
        q, _ = ik.solve(env.target, FaultSet(), HOME)
        for _ in range(int(round(SETTLE_S / env.config.policy_dt))):
            env.track(q)
        hands.append(env.hand_pose()[0].tolist())
    return hands


def agreement(a: list, b: list) -> dict:
    gaps = np.linalg.norm(np.array(a) - np.array(b), axis=1)
    return {
        "agree": int((gaps <= AGREE_M).sum()),
        "of": len(gaps),
        "gap_median_m": float(np.median(gaps)),
        "gap_max_m": float(gaps.max()),
        "gaps_m": gaps.round(4).tolist(),
    }


def main(feedforward: str = "planned", emulator: str = "inertia") -> dict:
    """`feedforward`: the leading set-point's torque feed-forward (QPConfig.setpoint_feedforward);
    `emulator`: "inertia" (each servo loop drives its link's inertia) or "lag" (inertia neglected)."""
    agent, seeds = load_pretrained(), list(SEEDS)
    controller = {"setpoint_feedforward": feedforward}
    dart = ReachEnv(plant="dart-servo", controller=controller)
    dart_pi0, dart_err = pi0_finals(dart, agent, seeds)
    dart_tracked = tracked_finals(dart, seeds)
    bus = paper_arm_bus(load=True, inertia=emulator == "inertia")
    try:
        plant = DynamixelPlant(bus.port, dt=0.01, realtime=True)
        env = ReachEnv(plant=plant, controller=controller)
        bus_pi0, bus_err = pi0_finals(env, agent, seeds)
        bus_tracked = tracked_finals(env, seeds)
        periods = plant.period_summary
        plant.close()
    finally:
        bus.close()
    return {
        "targets": len(seeds),
        "agree_within_m": AGREE_M,
        "setpoint_feedforward": feedforward,
        "emulator": emulator,
        "tracked": agreement(dart_tracked, bus_tracked),
        "pi0": {
            **agreement(dart_pi0, bus_pi0),
            "dart_servo_success": float(np.mean(np.array(dart_err) <= 0.02)),
            "bus_success": float(np.mean(np.array(bus_err) <= 0.02)),
        },
        "bus_periods": periods,
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--feedforward",
        choices=("planned", "static"),
        default="planned",
        help="the leading set-point's torque feed-forward (static: h only, no M q̈)",
    )
    parser.add_argument(
        "--emulator",
        choices=("inertia", "lag"),
        default="inertia",
        help="the emulated servos' motion: loops on the links' inertia, or first-order lags",
    )
    args = parser.parse_args()
    print(json.dumps(main(args.feedforward, args.emulator), indent=1))
