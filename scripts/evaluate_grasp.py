"""Grasp-and-lift over random object placements: the healthy arm (π0), then after BPM adapts to a
degree-1 fault of each mode (JSON on stdout, and `--out FILE`).

    python scripts/evaluate_grasp.py --placements 10 --episodes 10
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from tqdm import tqdm

from bpm_control.campaign.report import write_json_atomic
from bpm_control.learning import BPM, ReachEnv, load_pretrained
from bpm_control.learning.tasks.grasp import grasp_and_lift
from bpm_control.models import FaultSet

PLACEMENT_SEEDS = 1000  # placements are drawn from seeds 1000.. (not the adaptation's episodes)


def placements(policy, faults: FaultSet, count: int, label: str, first: int = PLACEMENT_SEEDS) -> dict:
    runs = [
        grasp_and_lift(policy, faults, seed=first + k)
        for k in tqdm(range(count), desc=f"grasp {label}", leave=False)
    ]
    return {
        "faults": str(faults),
        "lifted": int(sum(r["lifted"] for r in runs)),
        "placements": count,
        "rise_m": [round(r["object_rise_m"], 4) for r in runs],
        "reached_pre_grasp": int(sum(r["reached"] for r in runs)),
    }


def main(count: int, episodes: int, seed: int, first: int = PLACEMENT_SEEDS) -> dict:
    t0 = time.perf_counter()
    prior = load_pretrained()
    out = {
        "seed": seed,
        "adaptation_episodes": episodes,
        "first_placement_seed": first,
        "healthy": placements(prior.act, FaultSet(), count, "healthy", first),
    }
    rng = np.random.default_rng(seed)
    for mode in ("frozen", "offset", "imprecise"):
        faults = FaultSet.sample(mode, 1, rng)
        agent = BPM(prior, seed=seed)
        agent.learn(ReachEnv(faults=faults, seed=seed), episodes, progress=False)
        out[mode] = placements(agent, faults, count, str(faults), first)  # what BPM deploys
        out[mode]["deployed"] = "model candidate" if agent.deploys_model else "pi_theta"
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--placements", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=10, help="BPM adaptation episodes per fault")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--first-placement",
        type=int,
        default=PLACEMENT_SEEDS,
        help="seed of the first object placement (fresh placements: another range)",
    )
    parser.add_argument("--out", default=None, help="also write the JSON here")
    a = parser.parse_args()
    if a.placements < 1 or a.episodes < 1:
        parser.error(f"--placements and --episodes must be ≥ 1, got {a.placements}, {a.episodes}")
    if a.first_placement < 0:
        parser.error(f"--first-placement must be ≥ 0, got {a.first_placement}")
    result = main(a.placements, a.episodes, a.seed, a.first_placement)
    if a.out:
        write_json_atomic(result, a.out)
    print(json.dumps(result, indent=1))
