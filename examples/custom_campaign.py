"""A fault campaign of your own: chosen faults instead of drawn ones, a few methods, one report.

    python examples/custom_campaign.py --out my_campaign [--episodes 5] [--eval-episodes 5]

Two cells (an offset of the elbow and a frozen wrist), π0 alone against the oracle (told the
faults) and DDPG fine-tuning; the report, figures and claims table land in OUT, as
`bpm-control evaluate` writes them, and a rerun of the same command resumes.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from bpm_control.campaign import RunSpec, run_campaign, spec_config
from bpm_control.campaign.figures import write_figures
from bpm_control.models import FaultSet

CELLS = [("offset", "offset:3@45"), ("frozen", "frozen:6")]  # (mode, fault spec)
METHODS = ["pi0", "oracle", "ddpg-finetune"]


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", required=True, help="the campaign directory")
    parser.add_argument("--episodes", type=int, default=5, help="adaptation episodes (default %(default)s)")
    parser.add_argument("--eval-episodes", type=int, default=5, help="fresh targets (default %(default)s)")
    parser.add_argument("--seeds", type=int, default=1, help="seeds per cell (default %(default)s)")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated (default %(default)s)")
    args = parser.parse_args(argv)
    methods = args.methods.split(",")
    specs = [
        RunSpec(method, mode, len(FaultSet.parse(fault)), seed, fault, args.episodes, args.eval_episodes)
        for mode, fault in CELLS
        for seed in range(args.seeds)
        for method in methods
    ]
    config = spec_config(
        sorted({mode for mode, _ in CELLS}), [1], args.seeds, methods, args.episodes, args.eval_episodes
    )
    config["cells"] = [fault for _, fault in CELLS]  # a resume with other cells is refused
    report = run_campaign(Path(args.out), specs, config, workers=2)
    write_figures(report, Path(args.out))
    for run in report["runs"]:
        success = run["eval_success_rate"]
        print(f"{run['method']:>14} on {run['faults']:<12} seed {run['seed']}: success {success:.2f}")
    return report


if __name__ == "__main__":
    main()
