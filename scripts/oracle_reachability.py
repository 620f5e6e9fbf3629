"""Which of a campaign's evaluation targets can the fault-aware IK reach at all? (JSON on stdout)

For every oracle run in a report: its evaluation targets (the same seeds the campaign used), the
frozen joints at the angles the reset leaves them, and IK with the approach axis within the
success tilt, from the reset posture, HOME and seeded random starts. A target is reachable when
one of those poses puts the hand within the success distance with every link at least the QP's
margin from the others and the table (a pose inside the margins is one the safety layer never
lets the arm take). The search is not exhaustive, so the share is a lower bound on what a
tilt-bounded, clear pose could reach. The oracle's success rate is set against it.

    python scripts/oracle_reachability.py docs/campaign/report.json
"""

from __future__ import annotations

import json
import sys

import numpy as np

from bpm_control.controllers.config import QPConfig
from bpm_control.controllers.ik import FaultAwareIK
from bpm_control.learning import ReachEnv
from bpm_control.learning.common.seeds import evaluation_episode_seed
from bpm_control.learning.tasks.success import SUCCESS_ANGLE_DEG, SUCCESS_POSITION_M
from bpm_control.models import FaultSet

RANDOM_STARTS = 24


def reachable(faults: FaultSet, seed: int, episodes: int, ik: FaultAwareIK) -> list[bool]:
    env, rng, out = ReachEnv(faults=faults), np.random.default_rng(seed), []
    for k in range(episodes):
        env.reset(seed=evaluation_episode_seed(seed, k))
        q = env.plant.link_positions
        frozen_at = {f.joint: q[f.index] for f in faults.of_mode("frozen")}
        delta = faults.offset_vector(env.arm.nq)  # the links sit at the servo angles plus the offsets
        ok = False
        for start in (q, *(rng.uniform(env.arm.lower, env.arm.upper) for _ in range(RANDOM_STARTS))):
            pose, err = ik.solve(env.target, faults, start, frozen_at)
            if (
                err <= SUCCESS_POSITION_M
                and env.arm.collision_distances(pose + delta).min() >= QPConfig().margin
            ):
                ok = True
                break
        out.append(ok)
    return out


def main(path: str) -> dict:
    report = json.load(open(path))
    episodes = int(report["config"]["eval_episodes"])
    ik = FaultAwareIK(ReachEnv().arm, max_tilt_deg=SUCCESS_ANGLE_DEG)
    rows = []
    for run in report["runs"]:
        if run["method"] != "oracle":
            continue
        reach = reachable(FaultSet.parse(run["faults"]), int(run["seed"]), episodes, ik)
        share = float(np.mean(reach))
        rows.append(
            {
                "faults": run["faults"],
                "seed": run["seed"],
                "reachable": share,
                "oracle_success": run["eval_success_rate"],
                "oracle_over_reachable": run["eval_success_rate"] / share if share else None,
            }
        )
    below = [r for r in rows if r["reachable"] and r["oracle_success"] < 0.9 * r["reachable"]]
    return {
        "runs": len(rows),
        "all_reachable": sum(r["reachable"] == 1.0 for r in rows),
        "oracle_below_0.9_of_reachable": below,
        "rows": rows,
    }


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1] if len(sys.argv) > 1 else "docs/campaign/report.json"), indent=1))
