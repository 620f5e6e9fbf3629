"""π0's reach accuracy (a script that prints JSON; not a test).

    python scripts/evaluate_pi0.py [--policy PATH] [--targets 200] [--per-fault 20]

Healthy: success rate, median final position error and DART contact counts over fresh targets.
Then, without adaptation, one faulty joint at a time for each mode and each joint 1..7.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from bpm_control.learning import ReachEnv, evaluate, load_pretrained
from bpm_control.sim import FaultSet


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--policy", default=None)
    parser.add_argument("--targets", type=int, default=200)
    parser.add_argument("--per-fault", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    agent = load_pretrained(args.policy)
    healthy = evaluate(agent.act, ReachEnv(), args.targets, seed=0, progress=True)
    report = {"healthy": {k: v for k, v in healthy.items() if k != "episodes"}, "one_fault_no_adaptation": {}}
    for mode in ("frozen", "offset", "imprecise"):
        rates = {}
        for joint in range(1, 8):
            faults = FaultSet.parse(f"{mode}:{joint}")
            r = evaluate(agent.act, ReachEnv(faults=faults), args.per_fault, seed=1)
            rates[str(joint)] = r["success_rate"]
        report["one_fault_no_adaptation"][mode] = {
            "per_joint": rates,
            "mean": float(np.mean(list(rates.values()))),
        }
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
