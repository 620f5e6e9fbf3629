"""One adaptation run (the report's run object): a method, a fault, N episodes with evaluations after
5, 10 and N episodes on the cell's own targets (the same at every checkpoint and for every method
of the cell: a paired comparison)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from bpm_control.campaign.adapters import BUILDERS, Adapter, BuildArgs
from bpm_control.campaign.methods import METHODS, check_method
from bpm_control.controllers.solver import SolverFailure
from bpm_control.learning.baselines.oracle import TrueFaultModel
from bpm_control.learning.bpm import MemberInfo
from bpm_control.learning.bpm.config import BPMConfig
from bpm_control.learning.bpm.library import PriorLibrary, fault_key
from bpm_control.learning.common.episodes import summary_records
from bpm_control.learning.common.evaluation import evaluate
from bpm_control.learning.common.scalars import Scalars
from bpm_control.learning.common.seeds import cell_evaluation_seed, evaluation_episode_seed
from bpm_control.learning.ddpg.ddpg import DDPG
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.models import MODES, FaultSet

EVAL_CHECKPOINTS = (5, 10)  # evaluations after these many episodes, and after the last one
EVAL_SCALARS = (  # an evaluation's numbers that go to TensorBoard
    "success_rate",
    "median_position_error_m",
    "median_orientation_error_rad",
    "self_contacts",
    "table_contacts",
)


def episodes_to_success(records: list[dict]) -> int | None:
    """1-based index of the first successful adaptation episode (None if none succeeded)."""
    for i, r in enumerate(records):
        if r["success"]:
            return i + 1
    return None


def checkpoints(episodes: int) -> list[int]:
    return sorted({c for c in EVAL_CHECKPOINTS if c < episodes} | {episodes})


def evaluation_seeds(faults: FaultSet, seed: int) -> Callable[[int], int]:
    """Evaluation episode k's reset seed: the campaign cell's (mode, degree, seed) own targets for a
    fault of one mode, else the seed's."""
    mode = fault_key(faults)[0]
    if mode in MODES:
        return lambda k: cell_evaluation_seed(mode, len(faults), seed, k)
    return lambda k: evaluation_episode_seed(seed, k)


def _library_members(
    library: PriorLibrary | None, faults: FaultSet, leave_out: bool
) -> tuple[list, list, float]:
    if library is None:
        return [], [], 0.0
    entries = library.select(faults if leave_out else None)
    return (
        library.load(entries),
        [MemberInfo(e.name, e.faults) for e in entries],
        sum(e.wall_s for e in entries),
    )


def make_adapter(
    method: str,
    faults: FaultSet,
    seed: int,
    prior: DDPG | None,
    library: PriorLibrary | None,
    leave_out: bool = True,
    bpm_config: BPMConfig | None = None,
) -> tuple[Adapter, float]:
    """The method's adapter and the library pretraining seconds it draws on."""
    uses_library = METHODS[method].uses_library
    members, infos, cost = _library_members(library, faults, leave_out) if uses_library else ([], [], 0.0)
    if uses_library and not members:
        if library is not None and len(library):
            raise ValueError(
                f"leave-one-out removed every prior of the library {str(library.directory)!r} for "
                f"{faults} (each was trained on this fault's mode and joints); add priors of other "
                f"faults, or use --no-leave-out"
            )
        raise ValueError(f"method {method!r} needs a prior library (--library DIR)")
    return BUILDERS[method](BuildArgs(faults, seed, prior, members, infos, bpm_config)), cost


def _run_record(
    method: str,
    faults: FaultSet,
    seed: int,
    records: list[dict],
    evals: dict[int, dict],
    episodes: int,
    library_cost: float,
    wall_s: float,
) -> dict:
    """The method-independent part of a run's record."""
    final = evals[episodes]
    first = next(iter(evals.values()))
    return {
        "method": method,
        "mode": fault_key(faults)[0],
        "degree": len(faults),
        "joints": faults.joints,
        "faults": str(faults),
        "seed": seed,
        "episodes": summary_records(records),
        "eval_after": {str(c): e["success_rate"] for c, e in evals.items()},
        "eval_success_rate": final["success_rate"],
        "eval_median_position_error_m": final["median_position_error_m"],
        "eval_self_contacts": sum(e["self_contacts"] for e in evals.values()),
        "eval_table_contacts": sum(e["table_contacts"] for e in evals.values()),
        "eval_targets": first["targets"],
        "episodes_to_success": episodes_to_success(records),
        "prior": "library" if library_cost else "healthy",
        "wall_s": wall_s,
        "library_pretraining_s": library_cost,
    }


def run_adaptation(
    method: str,
    faults: FaultSet,
    episodes: int,
    seed: int = 0,
    eval_episodes: int = 20,
    prior: DDPG | None = None,
    progress: bool = True,
    library: PriorLibrary | None = None,
    leave_out: bool = True,
    save_policy: str | Path | None = None,
    bpm_config: BPMConfig | None = None,
    scalars: Scalars | None = None,
) -> dict:
    """Adapt `method` to `faults` for `episodes` episodes, evaluating greedily after 5, 10 and
    `episodes` episodes on `eval_episodes` targets of the cell (`evaluation_seeds`). `scalars`
    receives each adaptation episode's numbers (by episode) and each evaluation's (by episodes done)."""
    check_method(method)
    if episodes < 0:
        raise ValueError(f"episodes must be ≥ 0, got {episodes}")
    if save_policy is not None and not METHODS[method].learns_ddpg:
        raise ValueError(f"--save-policy: method {method!r} has no DDPG policy to save")
    t = time.perf_counter()
    adapter, library_cost = make_adapter(method, faults, seed, prior, library, leave_out, bpm_config)
    told = {"fault_model": TrueFaultModel} if METHODS[method].told_faults else {}
    env, eval_env = ReachEnv(faults=faults, seed=seed, **told), ReachEnv(faults=faults, **told)
    done, evals, records = 0, {}, []
    for c in checkpoints(episodes):
        records = adapter.learn(env, c - done, progress)
        if scalars is not None:
            for r in records[done:]:
                scalars.record("adapt", {k: v for k, v in r.items() if k != "episode"}, r["episode"])
        done = c
        if adapter.fixed and evals:  # a policy that does not adapt scores the same at every checkpoint
            evals[c] = next(iter(evals.values()))
        else:
            evals[c] = evaluate(
                adapter.policy(eval_env), eval_env, eval_episodes, reset_seed=evaluation_seeds(faults, seed)
            )
        if scalars is not None:
            scalars.record("eval", {k: evals[c][k] for k in EVAL_SCALARS}, c)
            scalars.flush()
    run = _run_record(method, faults, seed, records, evals, episodes, library_cost, time.perf_counter() - t)
    run.update(adapter.summary())
    counts = env.solve_counts.merged(eval_env.solve_counts)
    run["controller"] = asdict(counts)
    if counts.steps and counts.solver_errors == counts.steps:
        raise SolverFailure(
            f"every QP solve of the run failed ({counts.solver_errors} of {counts.steps}, "
            f"{method} on {faults}): {counts.first_solver_error}"
        )
    if save_policy is not None:
        adapter.save(save_policy)
    return run
