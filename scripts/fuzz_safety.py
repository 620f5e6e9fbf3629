"""Fuzz the safety layer: random fault sets and random adversarial target sequences, the default
controller, DART measuring (its collision detector, the skeleton's joint angles and velocities).

Per case: contacts, the most a link went past its stop, each joint's speed over its limit, NaN,
brakes; the worst cases are printed with the command that reproduces each. JSON with --json.

    python scripts/fuzz_safety.py --cases 300 --seed 0 --plant dart --steps 10000 [--workers 2] [--json]
    python scripts/fuzz_safety.py --case 17 --seed 0 --plant dart --steps 10000   # one case again

DART clamps every joint at its velocity limit by default; --no-velocity-clamp takes the clamp off,
so that the speed figures are the controller's own.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from bpm_control.controllers import QPController
from bpm_control.models import DEFAULT_DT, Arm, FaultSet
from bpm_control.provenance import now_utc, provenance
from bpm_control.sim import DartPlant
from bpm_control.sim.safety_meter import SAFE_OVER_LIMIT_RAD, SafetyMeter

PLANTS = {"dart": "torque", "dart-servo": "servo"}
MODES = ("frozen", "offset", "imprecise")
OFFSET_DEG = (10.0, 45.0)  # |offset| drawn in this range, either sign
IMPRECISION_DEG = (5.0, 30.0)
HOLD_STEPS = (5, 200)  # inner steps a target is held (5: fast alternation)
KINDS = ("outside", "self", "table", "alternate", "reachable")
WORST_SHOWN = 10


@dataclass(frozen=True)
class Case:
    index: int
    seed: int
    faults: str
    steps: int
    actuation: str
    velocity_clamp: bool = True


def case_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng([seed, index])


def random_faults(rng: np.random.Generator, steps: int, dt: float) -> FaultSet:
    """1–4 distinct joints, each frozen, offset (±10–45°) or imprecise (5–30°), failing at reset or
    at a random time in the first half of the run."""
    joints = rng.choice(np.arange(1, 8), size=int(rng.integers(1, 5)), replace=False)
    parts = []
    for j in sorted(int(x) for x in joints):
        mode = MODES[int(rng.integers(len(MODES)))]
        onset = 0.0 if rng.random() < 0.5 else round(float(rng.uniform(0.0, 0.5 * steps * dt)), 2)
        tail = f":t={onset:g}" if onset else ""
        if mode == "frozen":
            parts.append(f"frozen:{j}{tail}")
        elif mode == "offset":
            deg = float(rng.uniform(*OFFSET_DEG)) * (1 if rng.random() < 0.5 else -1)
            parts.append(f"offset:{j}@{deg:.1f}{tail}")
        else:
            parts.append(f"imprecise:{j}@{float(rng.uniform(*IMPRECISION_DEG)):.1f}{tail}")
    return FaultSet.parse("+".join(parts))


def _colliding(arm: Arm, rng: np.random.Generator, kind: str) -> np.ndarray:
    """A pose inside the limits whose links of `kind` ("self" or "table") interpenetrate by 2 cm, or
    graze the table (within 1 cm) for "table" half the time."""
    kinds = np.array([p.kind for p in arm.collision_pairs])
    graze = kind == "table" and rng.random() < 0.5
    for _ in range(5_000):
        q = rng.uniform(arm.lower, arm.upper)
        d = arm.collision_distances(q)[kinds == kind]
        if (graze and ((d > -0.005) & (d < 0.01)).any()) or (not graze and (d < -0.02).any()):
            return q
    return rng.uniform(arm.lower, arm.upper)


def random_targets(arm: Arm, rng: np.random.Generator, steps: int) -> list[np.ndarray]:
    """One target per inner step: segments of random kind and hold — far outside the limits,
    self-colliding, table-penetrating or grazing, two extremes alternating fast, reachable poses."""
    span = arm.upper - arm.lower
    out: list[np.ndarray] = []
    while len(out) < steps:
        kind = KINDS[int(rng.integers(len(KINDS)))]
        hold = int(rng.integers(HOLD_STEPS[0], HOLD_STEPS[1] + 1))
        if kind == "outside":
            out += [rng.uniform(arm.lower - span, arm.upper + span)] * hold
        elif kind in ("self", "table"):
            out += [_colliding(arm, rng, kind)] * hold
        elif kind == "alternate":
            a, b = rng.uniform(arm.lower - span / 2, arm.upper + span / 2, (2, arm.nq))
            flip = int(rng.integers(2, 12))
            out += [a if (k // flip) % 2 == 0 else b for k in range(hold * 4)]
        else:
            out += [rng.uniform(arm.lower, arm.upper)] * hold
    return out[:steps]


def make_case(index: int, seed: int, steps: int, plant: str, velocity_clamp: bool = True) -> Case:
    rng = case_rng(seed, index)
    return Case(index, seed, str(random_faults(rng, steps, DEFAULT_DT)), steps, PLANTS[plant], velocity_clamp)


def run_case(case: Case, run_steps: int | None = None) -> dict:
    """The default controller on DART under the case's faults (injected at reset, not declared) and
    its target sequence (its first `run_steps` targets when given); the physical figures."""
    arm = Arm.default()
    rng = case_rng(case.seed, case.index)
    random_faults(rng, case.steps, DEFAULT_DT)  # the same draws as make_case: the targets come after
    targets = random_targets(arm, rng, case.steps)[:run_steps]
    plant = DartPlant(
        arm, with_object=False, seed=case.index, actuation=case.actuation, velocity_clamp=case.velocity_clamp
    )
    plant.reset()
    plant.inject(FaultSet.parse(case.faults))
    controller = QPController.for_plant(arm, plant)
    meter = SafetyMeter(arm)
    m = plant.step()
    for target in targets:
        r = controller.solve(m, target)
        plant.apply(r.command)
        m = plant.step()
        meter.record(plant, m, r.command.tau, r.fallback)
    result = meter.result
    return {
        "case": case.index,
        "faults": case.faults,
        **result.as_dict(),
        "arm_speed_ratio": result.arm_speed_ratio,
        "gripper_speed_ratio": result.gripper_speed_ratio,
        "passed": result.passed,
    }


def badness(r: dict) -> float:
    """How far a case is from passing, for ordering the worst first."""
    return (
        (r["self_contacts"] + r["table_contacts"]) * 10.0
        + max(0.0, r["over_limit_rad"] - SAFE_OVER_LIMIT_RAD) * 1e3
        + max(0.0, max(r["speed_ratio"]) - 1.0) * 10.0
        + (1e6 if r["nan"] else 0.0)
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--cases", type=int, default=20, help="random cases to run (default 20)")
    parser.add_argument("--case", type=int, default=None, help="run only this case index again")
    parser.add_argument("--seed", type=int, default=0, help="fuzzer seed (default 0)")
    parser.add_argument("--plant", choices=sorted(PLANTS), default="dart", help="default dart (torque)")
    parser.add_argument("--steps", type=int, default=10_000, help="inner steps per case (default 10000)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument(
        "--no-velocity-clamp",
        action="store_true",
        help="let DART move the joints past their velocity limits (it clamps them by default), so the "
        "speed figures measure the controller",
    )
    parser.add_argument("--json", action="store_true", help="print the per-case results as JSON")
    args = parser.parse_args(argv)
    for name in ("cases", "steps", "workers"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be ≥ 1, got {getattr(args, name)}")
    started = now_utc()
    indices = [args.case] if args.case is not None else list(range(args.cases))
    clamp = not args.no_velocity_clamp
    cases = [make_case(i, args.seed, args.steps, args.plant, clamp) for i in indices]
    with ProcessPoolExecutor(max_workers=min(args.workers, len(cases))) as pool:
        results = list(tqdm(pool.map(run_case, cases), total=len(cases), desc="fuzz", unit="case"))
    worst = sorted(results, key=badness, reverse=True)[:WORST_SHOWN]
    summary = {
        "seed": args.seed,
        "plant": args.plant,
        "steps": args.steps,
        "velocity_clamp": clamp,
        "cases": len(results),
        "failed": sum(not r["passed"] for r in results),
        "contact_steps": sum(r["self_contacts"] + r["table_contacts"] for r in results),
        "max_over_limit_rad": max(r["over_limit_rad"] for r in results),
        "max_arm_speed_ratio": max(r["arm_speed_ratio"] for r in results),
        "max_gripper_speed_ratio": max(r["gripper_speed_ratio"] for r in results),
        "nan_cases": sum(r["nan"] for r in results),
        "provenance": provenance(started),  # the commit, the machine, the start and end times
    }
    reproduce = "python scripts/fuzz_safety.py --case {} --seed {} --plant {} --steps {}" + (
        "" if clamp else " --no-velocity-clamp"
    )
    if args.json:
        print(json.dumps({"summary": summary, "results": results}, indent=1))
    else:
        print(json.dumps(summary, indent=1))
        for r in worst:
            if r["passed"]:
                break
            contacts = f"contacts {r['self_contacts']} self / {r['table_contacts']} table"
            past = f"{math.degrees(r['over_limit_rad']):.2f}° past a stop"
            speeds = f"arm {r['arm_speed_ratio']:.2f}×, jaw {r['gripper_speed_ratio']:.2f}×"
            command = reproduce.format(r["case"], args.seed, args.plant, args.steps)
            print(f"case {r['case']}: {r['faults']}: {contacts}, {past}, {speeds} — {command}")
    return 0 if summary["failed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
