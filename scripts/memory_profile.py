"""Does the control loop leak? RSS and tracemalloc over a long closed-loop run (JSON on stdout).

One DART plant and one QPController (the default estimator, the mismatch monitor on) reach a new
random joint target (inside and beyond the limits) every 100 control steps. After `warmup` steps,
tracemalloc starts and RSS is sampled
every `every` steps; the output gives the RSS slope (least squares, MB per 1,000 steps), the Python
heap's growth by source line, and the count of live objects by type at the start and the end.

    python scripts/memory_profile.py --steps 200000
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import tracemalloc
from collections import Counter

import numpy as np
from tqdm import tqdm

from bpm_control import Arm
from bpm_control.controllers import QPController
from bpm_control.sim import DartPlant

PAGE_MB = os.sysconf("SC_PAGE_SIZE") / 2**20


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE_MB


def object_counts() -> Counter:
    gc.collect()
    return Counter(type(o).__name__ for o in gc.get_objects())


def main(steps: int, warmup: int, every: int, seed: int, trace: bool) -> dict:
    arm = Arm.default()
    rng = np.random.default_rng(seed)
    plant = DartPlant(arm, with_object=False, seed=seed)
    controller = QPController(arm, dt=plant.dt)
    plant.reset()
    m = plant.step()

    span = arm.upper - arm.lower

    def target() -> np.ndarray:  # joint targets inside and beyond the limits
        return rng.uniform(arm.lower - 0.3 * span, arm.upper + 0.3 * span)

    goal = target()
    samples, heap0, counts0 = [], None, None
    for k in tqdm(range(warmup + steps), desc="control steps", mininterval=2.0):
        if k == warmup:
            gc.collect()
            counts0 = object_counts()
            if trace:
                tracemalloc.start(5)
                heap0 = tracemalloc.take_snapshot()
        if k % 100 == 0:
            goal = target()
        r = controller.solve(m, goal)
        plant.apply(r.command)
        m = plant.step()
        if k >= warmup and (k - warmup) % every == 0:
            samples.append((k - warmup, rss_mb()))
    gc.collect()
    x, y = np.array(samples, float).T
    slope = float(np.polyfit(x / 1000.0, y, 1)[0])
    out = {
        "steps": steps,
        "warmup": warmup,
        "seed": seed,
        "rss_mb": {
            "after_warmup": float(y[0]),
            "end": float(y[-1]),
            "slope_mb_per_1000_steps": slope,
            "first_half_slope": float(np.polyfit(x[: len(x) // 2] / 1000.0, y[: len(y) // 2], 1)[0]),
            "second_half_slope": float(np.polyfit(x[len(x) // 2 :] / 1000.0, y[len(y) // 2 :], 1)[0]),
        },
    }
    counts1 = object_counts()
    grown = {name: counts1[name] - counts0.get(name, 0) for name in counts1}
    out["objects_grown"] = dict(sorted(((n, d) for n, d in grown.items() if d > 0), key=lambda t: -t[1])[:10])
    if trace:
        heap1 = tracemalloc.take_snapshot()
        stats = heap1.compare_to(heap0, "lineno")
        out["python_heap_growth_kb"] = float(sum(s.size_diff for s in stats) / 1024)
        out["top_growth"] = [
            {"where": str(s.traceback[0]), "kb": round(s.size_diff / 1024, 1), "blocks": s.count_diff}
            for s in stats[:8]
        ]
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--warmup", type=int, default=5_000)
    parser.add_argument("--every", type=int, default=1_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--no-trace", action="store_true", help="RSS only (tracemalloc slows every allocation)"
    )
    a = parser.parse_args()
    print(json.dumps(main(a.steps, a.warmup, a.every, a.seed, not a.no_trace), indent=1))
