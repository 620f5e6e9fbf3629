"""The fault campaign: every method × mode × degree × seed, in parallel, resumable."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import tempfile
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path

import numpy as np
from tqdm import tqdm

from bpm_control.campaign.methods import METHODS, check_method
from bpm_control.campaign.pool import run_in_pool, worker_setup
from bpm_control.campaign.report import (
    load_report,
    make_report,
    run_key,
    write_json_atomic,
)
from bpm_control.learning.common.files import directory_lock, remove_stale_temporaries
from bpm_control.learning.common.interrupts import Interrupted
from bpm_control.learning.common.seeds import split_seeds
from bpm_control.learning.tasks.success import SUCCESS_ANGLE_DEG, SUCCESS_POSITION_M
from bpm_control.models import MODES, FaultSet
from bpm_control.models.faults import check_modes
from bpm_control.provenance import git_state, now_utc, provenance

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunSpec:
    method: str
    mode: str
    degree: int
    seed: int
    faults: str
    episodes: int
    eval_episodes: int
    library: str | None = None  # the prior library's directory (for the methods that use one)
    leave_out: bool = True  # leave-one-out: no prior trained on this run's (mode, joints)

    @property
    def key(self) -> tuple:
        return (self.method, self.mode, self.degree, self.seed)

    def digest(self) -> str:
        """SHA-256 of the run's full settings: this spec and BPM's configuration (what a run that
        claims to be this one must have been made with)."""
        from bpm_control.learning.bpm.config import BPMConfig

        settings = {**asdict(self), "bpm_config": asdict(BPMConfig())}
        return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()


def draw_faults(mode: str, degree: int, seed: int) -> FaultSet:
    """The faulty joints of (mode, degree, seed): the same for every method, so they compare fairly."""
    return FaultSet.sample(mode, degree, np.random.default_rng([seed, degree, MODES.index(mode)]))


def plan(
    modes: list[str],
    degrees: list[int],
    seeds: int,
    methods: list[str],
    episodes: int,
    eval_episodes: int,
    library: str | None = None,
    leave_out: bool = True,
    split: str = "dev",
) -> list[RunSpec]:
    """Every (mode, degree, seed, method) run, on the first `seeds` run seeds of `split`."""
    run_seeds = split_seeds(split, seeds) if seeds >= 1 else []
    for m in methods:
        check_method(m)
    check_modes(modes)
    for d in degrees:
        if not 1 <= d <= 7:
            raise ValueError(f"fault degree must be 1..7, got {d}")
    if seeds < 1 or episodes < 0 or eval_episodes < 1:
        raise ValueError(
            f"need seeds ≥ 1, episodes ≥ 0, eval episodes ≥ 1 (got {seeds}, {episodes}, {eval_episodes})"
        )
    return [
        RunSpec(
            method,
            mode,
            degree,
            seed,
            str(draw_faults(mode, degree, seed)),
            episodes,
            eval_episodes,
            library if METHODS[method].uses_library else None,
            leave_out,
        )
        for mode in modes
        for degree in degrees
        for seed in run_seeds
        for method in methods
    ]


@lru_cache(maxsize=1)
def _prior():
    from bpm_control.learning import load_pretrained

    return load_pretrained()


def execute(spec: RunSpec) -> dict:
    """One run; the same function under the process pool and under Ray."""
    from bpm_control.campaign.run import run_adaptation
    from bpm_control.learning.bpm.library import PriorLibrary

    prior = _prior() if METHODS[spec.method].loads_prior else None
    library = PriorLibrary(spec.library) if spec.library else None
    run = run_adaptation(
        spec.method,
        FaultSet.parse(spec.faults),
        spec.episodes,
        seed=spec.seed,
        eval_episodes=spec.eval_episodes,
        prior=prior,
        progress=False,
        library=library,
        leave_out=spec.leave_out,
    )
    run["mode"], run["degree"] = spec.mode, spec.degree
    run["settings_digest"] = spec.digest()
    run.update(_source())
    return run


@lru_cache(maxsize=1)
def _source() -> dict:
    """The commit (and dirty flag) of the code a worker runs: recorded in each of its runs."""
    state = git_state()
    return {"commit": state["commit"], "dirty": state["dirty"]}


def check_writable(out: Path, flag: str = "--out") -> None:
    """ValueError naming `flag` unless a file can be written in the directory `out` (made if need be)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{flag} {str(out)!r} is not writable: {exc}") from exc


def run_campaign(
    out: str | Path,
    specs: list[RunSpec],
    config: dict,
    workers: int | None = None,
    executor: str = "process",
    address: str | None = None,
    progress: bool = True,
    force_new: bool = False,
    allow_mixed: bool = False,
) -> dict:
    """Run what `out/report.json` does not hold yet; rewrite the report after every finished run.
    Recorded runs from another commit, or with other settings, are refused (with `allow_mixed`,
    runs of other commits are kept and claims.md lists which came from which)."""
    out = Path(out)
    check_writable(out)
    with directory_lock(out, "campaign directory"):
        return _run_locked(out, specs, config, workers, executor, address, progress, force_new, allow_mixed)


def _run_locked(
    out: Path,
    specs: list[RunSpec],
    config: dict,
    workers: int | None,
    executor: str,
    address: str | None,
    progress: bool,
    force_new: bool,
    allow_mixed: bool,
) -> dict:
    path = out / "report.json"
    remove_stale_temporaries(path)  # a killed campaign's half-written reports (we hold the lock)
    if force_new:
        set_aside(path)
    existing = check_resume(load_report(path), config)
    runs = list(existing["runs"]) if existing else []
    check_recorded_runs(runs, specs, _source(), allow_mixed)
    started = (existing or {}).get("provenance", {}).get("started_utc") or now_utc()
    done = {run_key(r) for r in runs}
    todo = [s for s in specs if s.key not in done]
    config = {**config, "runs_planned": len(specs)}
    logger.info(
        "campaign %s: %d runs planned, %d recorded already, %d to run (%s)",
        path,
        len(specs),
        len(specs) - len(todo),
        len(todo),
        executor,
    )
    bar = tqdm(
        total=len(specs), initial=len(specs) - len(todo), disable=not progress, desc="campaign", unit="run"
    )

    def finished(run: dict) -> None:
        runs.append(run)
        write_json_atomic(make_report(config, runs, provenance(started)), path)
        bar.update(1)
        logger.info(
            "run %s %s seed %s: evaluation success %.2f in %.0f s (%d of %d recorded)",
            run.get("method"),
            run.get("faults"),
            run.get("seed"),
            run.get("eval_success_rate", float("nan")),
            run.get("wall_s", float("nan")),
            len(runs),
            len(specs),
        )

    try:
        if executor == "ray":
            _run_with_ray(todo, finished, address)
        elif executor == "process":
            run_in_pool(execute, [(s,) for s in todo], finished, workers or os.cpu_count() or 1)
        else:
            raise ValueError(f"unknown executor {executor!r}; expected 'process' or 'ray'")
    except Interrupted as stop:
        # every finished run, whatever the signal cut short
        write_json_atomic(make_report(config, runs, provenance(started)), path)
        stop.progress = f"{len(runs)} of {len(specs)} runs recorded in {path}"
        logger.warning("campaign stopped by a signal: %s", stop.progress)
        raise
    finally:
        bar.close()
    report = make_report(config, runs, provenance(started))
    write_json_atomic(report, path)
    return report


def check_recorded_runs(runs: list[dict], specs: list[RunSpec], source: dict, allow_mixed: bool) -> None:
    """One error for a recorded run this campaign would not have made: other settings (its digest),
    or (unless `allow_mixed`) another commit or a dirty tree than the code running now."""
    digests = {s.key: s.digest() for s in specs}
    for run in runs:
        key = run_key(run)
        name = f"{run['method']} {run['mode']} degree {run['degree']} seed {run['seed']}"
        if key in digests and run.get("settings_digest") != digests[key]:
            raise ValueError(
                f"report.json's run {name} was made with other settings (digest "
                f"{str(run.get('settings_digest'))[:12]}, now {digests[key][:12]}); use another --out, "
                "or --force-new to start over"
            )
        if allow_mixed:
            continue
        if (run.get("commit"), run.get("dirty")) != (source["commit"], source["dirty"]):
            raise ValueError(
                f"report.json's run {name} came from commit {run.get('commit')} (dirty: {run.get('dirty')}), "
                f"not {source['commit']} (dirty: {source['dirty']}); rerun at one commit with another "
                "--out or --force-new, or keep both with --allow-mixed"
            )


def set_aside(path: Path) -> Path | None:
    """Move an old report (readable or not) to `report.json.bak-<UTC time>`; None if there was none."""
    if not path.exists():
        return None
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S.%fZ")
    backup = path.with_name(f"{path.name}.bak-{stamp}")
    os.replace(path, backup)
    return backup


def _run_with_ray(todo: list[RunSpec], finished, address: str | None) -> None:
    try:
        import ray
    except ImportError as exc:
        raise ValueError("--executor ray needs the 'ray' extra: pip install -e '.[ray]'") from exc
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(_execute_on_ray)
    pending = [remote.remote(s) for s in todo]
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            finished(ray.get(ready[0]))
    except BaseException:
        for ref in pending:  # queued and running tasks alike; finished ones were recorded
            ray.cancel(ref, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()


def _execute_on_ray(spec: RunSpec) -> dict:
    worker_setup()
    return execute(spec)


def spec_config(
    modes: list[str],
    degrees: list[int],
    seeds: int,
    methods: list[str],
    episodes: int,
    eval_episodes: int,
    library: dict | None = None,
    split: str = "dev",
) -> dict:
    """The campaign's settings as report.json records them (a resume with other settings is refused)."""
    from dataclasses import asdict

    from bpm_control.learning.bpm.config import BPMConfig

    return {
        "modes": modes,
        "degrees": degrees,
        "seeds": seeds,
        "split": split,
        "run_seeds": split_seeds(split, seeds),
        "methods": methods,
        "episodes": episodes,
        "eval_episodes": eval_episodes,
        "success_position_m": SUCCESS_POSITION_M,
        "success_angle_deg": SUCCESS_ANGLE_DEG,
        "library": library,
        "bpm_config": asdict(BPMConfig()),
    }


SETTINGS_COMPARED = (
    "modes",
    "degrees",
    "seeds",
    "split",
    "methods",
    "episodes",
    "eval_episodes",
    "success_position_m",
    "success_angle_deg",
    "bpm_config",
)


def check_resume(existing: dict | None, config: dict, force_new: bool = False) -> dict | None:
    """The report to resume, or None; one error when it was made with other settings. Every
    compared setting must be present and equal: a report that does not record one cannot show that
    its runs were made with this one."""
    if existing is None or force_new:
        return None
    old = existing.get("config", {})
    for key in SETTINGS_COMPARED:
        if key not in old:
            raise ValueError(
                f"report.json records no {key!r} setting, so its runs may have been made with "
                f"another; use another --out, or --force-new to start over"
            )
        if old[key] != config.get(key):
            raise ValueError(
                f"report.json was made with {key}={old[key]!r}, not {config.get(key)!r}; "
                "use another --out, or --force-new to start over"
            )
    return existing
