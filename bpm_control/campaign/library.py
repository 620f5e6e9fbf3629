"""Building the prior library: one prior per fault, pretrained from π0 (resumable, in parallel, one
index), and adding an adapted policy as a prior (past policy updates become priors)."""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from tqdm import tqdm

from bpm_control.campaign.methods import DEFAULT_PRIOR_STEPS
from bpm_control.campaign.pool import run_in_pool
from bpm_control.learning.bpm.library import (
    INDEX,
    PriorEntry,
    PriorLibrary,
    prior_name,
    sha256_of,
)
from bpm_control.learning.common.files import directory_lock, remove_stale_temporaries
from bpm_control.learning.common.interrupts import Interrupted
from bpm_control.models import FaultSet


def pretrain_prior(directory: str, faults: str, steps: int, seed: int) -> dict:
    """One prior: DDPG warm-started from π0 on an arm with `faults` (a worker's job)."""
    from bpm_control.learning.ddpg.pretraining import pretrain
    from bpm_control.learning.ddpg.shipped import load_pretrained

    out = Path(directory) / f"{prior_name(faults)}.pt"
    t = time.perf_counter()
    pretrain(out, steps, seed=seed, faults=faults, init=load_pretrained(), progress=False)
    from bpm_control.learning.ddpg.pretraining import checkpoint_path

    checkpoint_path(out).unlink(missing_ok=True)  # the training state is not needed once the prior exists
    return {
        "name": prior_name(faults),
        "faults": faults,
        "source": "pretrained",
        "steps": steps,
        "seed": seed,
        "sha256": sha256_of(out),
        "wall_s": time.perf_counter() - t,
    }


def build_library(
    directory: str | Path,
    faults: list[str],
    steps: int = DEFAULT_PRIOR_STEPS,
    seed: int = 0,
    workers: int | None = None,
    progress: bool = True,
) -> PriorLibrary:
    """Pretrain the priors of `faults` that `directory` does not hold yet; the index is rewritten
    after each one, so an interrupted build resumes where it stopped."""
    directory = Path(directory)
    for spec in faults:
        FaultSet.parse(spec)  # every spec checked before any work
    with directory_lock(directory, "library"):
        remove_stale_temporaries(directory / INDEX)
        for spec in faults:  # a killed build's half-written policy files
            remove_stale_temporaries(directory / f"{prior_name(spec)}.pt")
        library = PriorLibrary(directory)
        todo = [f for f in faults if not library.check_recipe(f, steps, seed)]
        bar = tqdm(
            total=len(faults),
            initial=len(faults) - len(todo),
            disable=not progress,
            desc="priors",
            unit="prior",
        )

        def finished(result: dict) -> None:
            library.add(PriorEntry(**result))
            bar.update(1)

        try:
            if todo:
                run_in_pool(
                    pretrain_prior,
                    [(str(directory), f, steps, seed) for f in todo],
                    finished,
                    min(workers or os.cpu_count() or 1, len(todo)),
                )
        except Interrupted as stop:
            stop.progress = f"{len(library)} of {len(faults)} priors recorded in {directory / INDEX}"
            raise
        finally:
            bar.close()
    return library


def add_run_prior(directory: str | Path, policy_file: str | Path, faults: str) -> PriorEntry:
    """Copy an adapted policy (`adapt --save-policy`) into the library as a prior for `faults`."""
    from bpm_control.learning.ddpg.ddpg import DDPG

    directory, policy_file = Path(directory), Path(policy_file)
    FaultSet.parse(faults)
    if not policy_file.is_file():
        raise ValueError(f"--from-run {str(policy_file)!r}: no such policy file")
    DDPG.load(policy_file)  # refuses a file that is not a policy, before anything is copied
    digest = sha256_of(policy_file)
    with directory_lock(directory, "library"):
        library = PriorLibrary(directory)
        entry = PriorEntry(f"{prior_name(faults)}-run-{digest[:8]}", faults, "run", 0, 0, digest, 0.0)
        tmp = directory / f".{entry.name}.pt.tmp"
        shutil.copyfile(policy_file, tmp)
        os.replace(tmp, library.path_of(entry))
        library.add(entry)
    return entry
