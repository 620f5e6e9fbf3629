"""π0 alone under one imprecise joint at several bounds, on dev-split seeds (a script that prints JSON).

    python scripts/imprecise_bound.py [--bounds 10,20,30] [--cells 14] [--targets 10] [--out FILE]

Chooses the campaign's imprecise bound: the smallest at which π0 without adaptation fails (success
below one half) on most degree-1 cells, so that the mode can tell methods apart. Each cell is the
campaign's draw of one faulty joint for a dev seed, evaluated on that cell's own targets.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from bpm_control.learning import ReachEnv, evaluate, load_pretrained
from bpm_control.learning.common.files import atomic_write
from bpm_control.learning.common.seeds import cell_evaluation_seed, split_seeds
from bpm_control.models import MODES, FaultSet

FAILING_BELOW = 0.5


def main() -> None:
    parser = argparse.ArgumentParser(formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--bounds", default="10,15,20,25,30", help="imprecise bounds to try, degrees")
    parser.add_argument("--cells", type=int, default=14, help="dev seeds (one degree-1 cell each)")
    parser.add_argument("--targets", type=int, default=10, help="evaluation targets per cell")
    parser.add_argument("--out", default=None, help="also write the JSON here")
    args = parser.parse_args()
    bounds = [float(b) for b in args.bounds.split(",")]
    torch.set_num_threads(1)
    agent = load_pretrained()
    seeds = split_seeds("dev", args.cells)
    rows = []
    for bound in tqdm(bounds, desc="bounds"):
        cells = []
        for seed in seeds:
            rng = np.random.default_rng([seed, 1, MODES.index("imprecise")])
            faults = FaultSet.sample("imprecise", 1, rng, magnitude_deg=bound)
            r = evaluate(
                agent.act,
                ReachEnv(faults=faults),
                args.targets,
                reset_seed=lambda k, s=seed: cell_evaluation_seed("imprecise", 1, s, k),
            )
            cells.append({"seed": seed, "faults": str(faults), "success_rate": r["success_rate"]})
        rates = np.array([c["success_rate"] for c in cells])
        rows.append(
            {
                "bound_deg": bound,
                "mean_success": float(rates.mean()),
                "cells_failing": int((rates < FAILING_BELOW).sum()),
                "cells": cells,
            }
        )
    report = {"split": "dev", "failing_below": FAILING_BELOW, "targets_per_cell": args.targets}
    report["bounds"] = rows
    text = json.dumps(report, indent=1)
    if args.out:
        atomic_write(Path(args.out), lambda f: f.write(text.encode()))
    print(text)


if __name__ == "__main__":
    main()
