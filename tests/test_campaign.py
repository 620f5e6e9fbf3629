"""The campaign: a tiny one end to end, its report schema, resumption after a kill, bad input."""

import json
import multiprocessing as mp
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest

from bpm_control.campaign import plan, run_campaign, spec_config
from bpm_control.campaign.claims import claims_table
from bpm_control.campaign.figures import write_figures
from bpm_control.campaign.report import schema
from bpm_control.cli import main

TINY = dict(modes=["frozen"], degrees=[1], seeds=2, methods=["oracle", "itae"], episodes=2, eval_episodes=2)


def _campaign(out: str) -> None:
    specs = plan(**TINY)
    run_campaign(out, specs, spec_config(**TINY), workers=1, progress=False)


def _children(pid: int) -> list[int]:
    text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    return [int(p) for p in text.split()]


def _all_gone(pids: list[int], wait: float = 10.0) -> bool:
    deadline = time.time() + wait
    while time.time() < deadline:
        alive = [
            p
            for p in pids
            if Path(f"/proc/{p}").exists() and Path(f"/proc/{p}/stat").read_text().split()[2] != "Z"
        ]
        if not alive:
            return True
        time.sleep(0.1)
    return False


def test_tiny_campaign_end_to_end(tmp_path):
    specs = plan(**TINY)
    report = run_campaign(tmp_path, specs, spec_config(**TINY), workers=2, progress=False)
    jsonschema.validate(report, schema())
    on_disk = json.loads((tmp_path / "report.json").read_text())
    jsonschema.validate(on_disk, schema())
    assert len(on_disk["runs"]) == 4
    assert {r["method"] for r in on_disk["runs"]} == {"oracle", "itae"}
    # the same joints for every method at a given seed
    joints = {(r["seed"], tuple(r["joints"])) for r in on_disk["runs"]}
    assert len(joints) == 2
    for path in write_figures(report, tmp_path):
        assert path.stat().st_size > (5000 if path.suffix in (".png", ".svg") else 100)
    curves = json.loads((tmp_path / "figures.json").read_text())["learning_curves"]["frozen"]["oracle"]
    assert all(lo <= m <= hi for lo, m, hi in zip(curves["q25"], curves["median"], curves["q75"]))
    assert "| 4. bpm above" in claims_table(report)


def test_shipped_figures_are_a_regeneration_of_the_shipped_report(tmp_path):
    """docs/campaign's PNGs come from docs/campaign/report.json with the current figure code."""
    import matplotlib.image as mpimg

    shipped = Path(__file__).resolve().parents[1] / "docs" / "campaign"
    report = json.loads((shipped / "report.json").read_text())
    write_figures(report, tmp_path)
    names = ("learning_curves", "learning_curves_more", "success_boxes")
    for name in [f"{n}{size}.png" for n in names for size in ("", "_column")]:
        new, old = mpimg.imread(tmp_path / name), mpimg.imread(shipped / name)
        assert new.shape == old.shape, name
        assert np.abs(new - old).mean() < 2e-3, name  # the same picture (fonts may differ by a pixel)
        assert (shipped / name.replace(".png", ".svg")).exists()
    figures = json.loads((shipped / "figures.json").read_text())
    assert figures == json.loads((tmp_path / "figures.json").read_text())


def test_campaign_resumes_after_a_kill_without_loss_or_duplicates(tmp_path):
    child = mp.get_context("spawn").Process(target=_campaign, args=(str(tmp_path),))
    child.start()
    report_path = tmp_path / "report.json"
    deadline = time.time() + 300
    while time.time() < deadline:
        if report_path.exists() and json.loads(report_path.read_text())["runs"]:
            break
        time.sleep(0.1)
    workers = _children(child.pid)
    child.kill()
    child.join()
    assert workers and _all_gone(workers)  # the pool's workers died with the campaign
    partial = json.loads(report_path.read_text())["runs"]
    assert 1 <= len(partial) < 4
    _campaign(str(tmp_path))
    runs = json.loads(report_path.read_text())["runs"]
    keys = [(r["method"], r["mode"], r["degree"], r["seed"]) for r in runs]
    assert len(keys) == len(set(keys)) == 4
    assert all(r in runs for r in partial)  # what was done before the kill was kept, not redone


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--methods", "bpm,teleport"], "unknown method 'teleport'"),
        (["--modes", "rusty"], "unknown fault mode 'rusty'"),
        (["--degrees", "0"], "degree must be 1..7, got 0"),
        (["--degrees", "8"], "degree must be 1..7, got 8"),
        (["--out", "/proc/not-here"], "is not writable"),
    ],
)
def test_bad_campaign_input_fails_before_any_work(argv, message, capsys, tmp_path):
    args = ["evaluate", "--out", str(tmp_path / "out"), *argv]
    assert main(args) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out" / "report.json").exists()


def _without_times(run: dict) -> dict:
    return {k: v for k, v in run.items() if k not in ("wall_s",)}


def test_ray_and_the_process_pool_give_identical_runs(tmp_path):
    """The same specs on a local Ray instance and on the process pool: the same runs, field for field
    (wall times aside)."""
    ray = pytest.importorskip("ray")
    specs = plan(**{**TINY, "seeds": 1})
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        by_ray = run_campaign(tmp_path / "ray", specs, spec_config(**TINY), executor="ray", progress=False)
    finally:
        ray.shutdown()
    by_pool = run_campaign(tmp_path / "pool", specs, spec_config(**TINY), workers=2, progress=False)
    jsonschema.validate(by_ray, schema())
    assert len(by_ray["runs"]) == 2
    assert [_without_times(r) for r in by_ray["runs"]] == [_without_times(r) for r in by_pool["runs"]]


def test_the_report_records_where_it_came_from_and_resume_refuses_another_commit(tmp_path):
    from bpm_control.campaign.report import load_report
    from bpm_control.provenance import git_state

    small = {**TINY, "seeds": 1, "methods": ["oracle"]}
    specs = plan(**small)
    report = run_campaign(tmp_path, specs, spec_config(**small), workers=1, progress=False)
    source = git_state()
    p = report["provenance"]
    assert (p["commit"], p["dirty"]) == (source["commit"], source["dirty"])
    recorded = ("package_version", "python", "packages", "cpu_model", "cpu_cores", "started_utc", "ended_utc")
    assert all(p[key] for key in recorded)
    assert p["packages"]["torch"].startswith("2.")
    (run,) = report["runs"]
    assert run["settings_digest"] == specs[0].digest() and run["commit"] == source["commit"]
    path = tmp_path / "report.json"
    on_disk = json.loads(path.read_text())
    on_disk["runs"][0]["commit"] = "0" * 40
    path.write_text(json.dumps(on_disk))
    with pytest.raises(ValueError, match="came from commit 0000000000"):
        run_campaign(tmp_path, specs, spec_config(**small), workers=1, progress=False)
    kept = run_campaign(tmp_path, specs, spec_config(**small), workers=1, progress=False, allow_mixed=True)
    assert kept["runs"][0]["commit"] == "0" * 40  # nothing rerun: the old run kept, and named
    assert "Runs by commit: 0000000000" in claims_table(kept)
    on_disk["runs"][0]["settings_digest"] = "f" * 64
    path.write_text(json.dumps(on_disk))
    with pytest.raises(ValueError, match="made with other settings"):
        run_campaign(tmp_path, specs, spec_config(**small), workers=1, progress=False, allow_mixed=True)
    assert load_report(path)["runs"][0]["settings_digest"] == "f" * 64  # refused before any change


def test_each_cell_draws_its_own_evaluation_targets_the_same_for_all_its_methods(tmp_path):
    cells = dict(modes=["frozen"], degrees=[1, 2], seeds=1, methods=["oracle", "pi0"], episodes=0)
    report = run_campaign(
        tmp_path, plan(**cells, eval_episodes=2), spec_config(**cells, eval_episodes=2), progress=False
    )
    targets = {(r["degree"], r["method"]): r["eval_targets"] for r in report["runs"]}
    assert all(len(t) == 2 and len(t[0]) == 3 for t in targets.values())
    assert targets[(1, "oracle")] == targets[(1, "pi0")] and targets[(2, "oracle")] == targets[(2, "pi0")]
    assert targets[(1, "oracle")] != targets[(2, "oracle")]


def test_seed_splits_are_disjoint_and_a_campaign_runs_on_its_splits_seeds():
    from bpm_control.learning.common.seeds import (
        SPLITS,
        cell_evaluation_seed,
        split_seeds,
        training_episode_seed,
    )

    assert not set(SPLITS["dev"]) & set(SPLITS["test"]) and 0 not in SPLITS["dev"]
    assert {s.seed for s in plan(**TINY, split="test")} == set(split_seeds("test", 2)) == {1000, 1001}
    assert {s.seed for s in plan(**TINY)} == {1, 2}
    highest_training = training_episode_seed(max(SPLITS["test"]), 10**6)
    assert cell_evaluation_seed("frozen", 1, 1, 0) > highest_training
    with pytest.raises(ValueError, match="unknown seed split 'train'"):
        plan(**TINY, split="train")


def _run(method, mode, degree, seed, success, to_success=3):
    return {
        "method": method,
        "mode": mode,
        "degree": degree,
        "seed": seed,
        "eval_success_rate": success,
        "episodes_to_success": to_success,
        "episodes": [],
    }


def test_claims_say_no_data_where_there_is_none():
    report = {
        "config": {"episodes": 20},
        "runs": [_run("bpm", "frozen", 1, 0, 0.8), _run("oracle", "frozen", 1, 0, 1.0)],
    }
    table = claims_table(report)
    assert "nan" not in table
    claims = table.split("\n\n")[0]
    rows = [line for line in claims.splitlines() if line.startswith("| ") and "claim" not in line]
    assert len(rows) == 8 and all(row.rstrip().endswith("| no data |") for row in rows), table


def test_claims_judge_where_there_is_data():
    runs = [
        _run(m, mode, d, 0, s)
        for m, s in (("bpm", 0.9), ("bpm-nofilter", 0.6), ("ddpg-finetune", 0.5))
        for mode in ("frozen", "imprecise")
        for d in (1, 4)
    ]
    table = claims_table({"config": {"episodes": 20}, "runs": runs})
    row = next(line for line in table.splitlines() if line.startswith("| 4. bpm above"))
    assert (
        "bpm 0.90 vs bpm-nofilter 0.60" in row
        and "+0.30 [95% CI +0.30, +0.30]: above, W/T/L 4/0/0, n=4 cells of 1 seeds" in row
        and row.endswith("| reproduced |")
    ), row


def _curve_run(method, seed, successes):
    run = _run(method, "offset", 1, seed, 1.0)
    run["episodes"] = [{"success": bool(x)} for x in successes]
    return run


def test_an_auc_a_hair_above_with_an_interval_across_zero_is_not_above():
    ft = [_curve_run("ddpg-finetune", seed, [1, 0, 1, 0]) for seed in range(5)]
    bpm = [_curve_run("bpm", 0, [1, 1, 1, 0]), _curve_run("bpm", 1, [1, 0, 0, 0])]
    bpm += [_curve_run("bpm", seed, [1, 0, 1, 0]) for seed in (2, 3)] + [_curve_run("bpm", 4, [1, 1, 1, 0])]
    table = claims_table({"config": {"episodes": 4}, "runs": ft + bpm})
    row = next(line for line in table.splitlines() if line.startswith("| offset: BPM's AUC above"))
    assert "diff +0.05 [95% CI -0.10, +0.20]" in row and row.endswith("| missed |"), row
    ahead = [_curve_run("bpm", seed, [1, 1, 1, 0]) for seed in range(5)]
    row = next(
        line
        for line in claims_table({"config": {"episodes": 4}, "runs": ft + ahead}).splitlines()
        if line.startswith("| offset: BPM's AUC above")
    )
    assert "diff +0.25 [95% CI +0.25, +0.25]" in row and row.endswith("| met |"), row


def test_paired_statistics_pair_by_seed_and_bootstrap_the_difference():
    from bpm_control.campaign.claims import bootstrap_ci, paired

    runs = [_run("bpm", "offset", 1, seed, 0.5 + 0.1 * seed) for seed in range(5)]
    runs += [_run("ddpg-finetune", "offset", 1, seed, 0.4 + 0.1 * seed) for seed in range(5)]
    runs += [_run("ddpg-finetune", "offset", 1, 9, 0.0)]  # no partner: not paired
    p = paired({"config": {"episodes": 20}, "runs": runs}, "bpm", "ddpg-finetune", "final")
    assert p["n"] == 5 and p["wins"] == 5 and p["diff_mean"] == pytest.approx(0.1)
    assert p["diff_ci"] == pytest.approx((0.1, 0.1))  # every paired difference is 0.1
    lo, hi = bootstrap_ci(np.array([0.0, 1.0] * 10))
    assert lo < 0.5 < hi and hi - lo < 0.6  # ≈ ±2 standard errors (0.11) of a mean of 20 coin flips


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda r: r["runs"][0].pop("seed"), "run 0 has no valid 'seed'"),
        (lambda r: r["runs"][0].update(method="teleport"), "unknown method 'teleport'"),
        (lambda r: r["runs"][0].update(eval_success_rate=1.5), "outside \\[0, 1\\]"),
        (lambda r: r.update(version=99), "not a version-1 campaign report"),
    ],
)
def test_a_damaged_report_is_refused_before_a_resume(tmp_path, damage, message):
    from bpm_control.campaign.report import load_report

    report = {
        "version": 1,
        "config": {},
        "summary": [],
        "runs": [_run("oracle", "frozen", 1, 0, 0.5) | {"joints": [2], "episodes": []}],
    }
    damage(report)
    (tmp_path / "report.json").write_text(json.dumps(report))
    with pytest.raises(ValueError, match=message):
        load_report(tmp_path / "report.json")


def test_a_second_campaign_in_the_same_directory_is_refused(tmp_path):
    from bpm_control.learning.common.files import directory_lock

    with directory_lock(tmp_path, "campaign directory"):
        with pytest.raises(ValueError, match="in use by another process"):
            run_campaign(tmp_path, plan(**{**TINY, "seeds": 1}), spec_config(**TINY), progress=False)


def test_resume_with_other_settings_is_refused(tmp_path):
    from bpm_control.campaign.campaign import check_resume

    old = {"config": {**spec_config(**TINY)}, "runs": []}
    with pytest.raises(ValueError, match="episodes=.*--force-new"):
        check_resume(old, {**spec_config(**TINY), "episodes": 99})
    assert check_resume(old, {**spec_config(**TINY), "episodes": 99}, force_new=True) is None


def test_a_killed_writers_temp_files_are_removed_on_the_next_start(tmp_path):
    stale = tmp_path / ".report.json.abc123.tmp"
    stale.write_text("{half a report")
    run_campaign(
        tmp_path,
        plan(**{**TINY, "seeds": 1, "methods": ["oracle"]}),
        spec_config(**{**TINY, "seeds": 1, "methods": ["oracle"]}),
        progress=False,
    )
    assert not stale.exists() and (tmp_path / "report.json").exists()


def test_every_method_is_built_behind_one_protocol():
    """One builder per registered method, each object with learn / policy / summary / save, and a
    run that names no method (no per-method branch)."""
    import inspect

    from bpm_control.campaign import run
    from bpm_control.campaign.adapters import BUILDERS
    from bpm_control.campaign.methods import METHODS

    assert set(BUILDERS) == set(METHODS)
    source = inspect.getsource(run)
    assert [name for name in METHODS if f'"{name}"' in source] == []


def test_every_target_is_judged_by_its_own_rule_from_the_table():
    from bpm_control.campaign.claims import TARGETS, targets_table

    runs = [_run("bpm", "frozen", 1, seed, 0.8) for seed in range(3)]
    runs += [_run("oracle", "frozen", 1, seed, 1.0) for seed in range(3)]
    runs += [_run("bpm", "frozen", 2, seed, 0.0) for seed in range(3)]  # degree 2: not the target's cells
    runs += [_run("oracle", "frozen", 2, seed, 1.0) for seed in range(3)]
    row = next(line for line in targets_table({"config": {}, "runs": runs}).splitlines() if "0.9 ×" in line)
    assert "0.80 vs 0.9 × 1.00: diff -0.10 [95% CI -0.10, -0.10], n=3" in row and row.endswith("| missed |")
    runs = [{**r, "eval_success_rate": 0.9} if r["method"] == "bpm" else r for r in runs]
    row = next(line for line in targets_table({"config": {}, "runs": runs}).splitlines() if "0.9 ×" in line)
    assert row.endswith("| met |"), row  # a tie is not below
    assert {t.want for t in TARGETS} == {"above", "not below"}


def test_the_interval_resamples_seeds_not_cells():
    """Two cells of one seed move together: resampling seeds (clusters) gives a wider interval than
    treating the cells as independent, and with one cell per seed it is the plain bootstrap."""
    from bpm_control.campaign.claims import bootstrap_ci, cluster_mean_ci

    per_seed = np.array([0.5, -0.3, 0.4, -0.2, 0.3])
    values, seeds = np.repeat(per_seed, 2), np.repeat(np.arange(5), 2)
    clustered, independent = cluster_mean_ci(values, seeds), bootstrap_ci(values)
    assert clustered[1] - clustered[0] > 1.2 * (independent[1] - independent[0])
    assert cluster_mean_ci(per_seed, np.arange(5)) == bootstrap_ci(per_seed)


def test_claims_are_computed_on_the_cells_pi0_and_the_oracle_say_are_informative():
    from bpm_control.campaign.claims import informative_cells, paired

    runs = []
    for seed in range(4):
        solved = seed < 2  # π0 already succeeds everywhere in the cells of seeds 0 and 1
        runs += [
            _run("pi0", "offset", 1, seed, 1.0 if solved else 0.3),
            _run("oracle", "offset", 1, seed, 1.0),
        ]
        runs += [_run("bpm", "offset", 1, seed, 1.0 if solved else 0.9)]
        runs += [_run("ddpg-finetune", "offset", 1, seed, 1.0 if solved else 0.5)]
    runs += [_run(m, "frozen", 4, 0, 0.0) for m in ("pi0", "oracle", "bpm", "ddpg-finetune")]  # nobody
    report = {"config": {"episodes": 20}, "runs": runs}
    cells, left_out = informative_cells(report)
    assert cells == {("offset", 1, 2), ("offset", 1, 3)}
    assert left_out == [("frozen", 4, 0), ("offset", 1, 0), ("offset", 1, 1)]
    p = paired(report, "bpm", "ddpg-finetune", "final", cells)
    assert p["n"] == 2 and p["diff_mean"] == pytest.approx(0.4) and p["verdict"] == "above"
    assert "Left out of the claims as uninformative (3 cells" in claims_table(report)


def test_claim_two_is_a_trend_test_across_degrees_for_both_bpm_variants():
    runs = []
    for seed in range(4):
        for degree in (1, 2, 3, 4):
            runs.append(_run("bpm", "frozen", degree, seed, 1.0 - 0.2 * degree + 0.05 * (seed % 2)))
            runs.append(_run("bpm-model", "frozen", degree, seed, 0.8))  # flat: no drop
    table = claims_table({"config": {"episodes": 20}, "runs": runs})
    bpm = next(line for line in table.splitlines() if line.startswith("| 2. bpm's"))
    flat = next(line for line in table.splitlines() if line.startswith("| 2. bpm-model's"))
    assert "slope -0.200 per joint" in bpm and bpm.endswith("| reproduced |"), bpm
    assert "slope +0.000 per joint" in flat and flat.endswith("| not reproduced |"), flat


def test_learning_curve_figures_hold_at_most_four_methods_each():
    from bpm_control.campaign.figures import CURVES_PER_PANEL, curve_groups
    from bpm_control.campaign.methods import METHOD_NAMES

    groups = curve_groups(list(METHOD_NAMES))
    assert all(1 <= len(g) <= CURVES_PER_PANEL for g in groups)
    assert sorted(m for g in groups for m in g) == sorted(METHOD_NAMES)
    assert groups[0][:3] == ["bpm", "bpm-nofilter", "ddpg-finetune"]


def test_every_method_has_its_own_colour():
    from bpm_control.campaign.figures import STYLE
    from bpm_control.campaign.methods import METHOD_NAMES

    assert set(METHOD_NAMES) <= set(STYLE)
    assert len({STYLE[m] for m in METHOD_NAMES}) == len(METHOD_NAMES)


def test_every_figure_comes_for_a_page_and_for_a_paper_column(tmp_path):
    """Printed at its size, a column figure is 3.5 in wide and a page figure 7 in (legends inside)."""
    import matplotlib.image as mpimg

    from bpm_control.campaign.figures import COLUMN_WIDTH_IN, DPI, PAGE_WIDTH_IN

    report = json.loads(
        (Path(__file__).resolve().parents[1] / "docs" / "campaign-dev" / "report.json").read_text()
    )
    write_figures(report, tmp_path)
    for name in ("learning_curves", "learning_curves_more", "success_boxes"):
        page = mpimg.imread(tmp_path / f"{name}.png").shape
        column = mpimg.imread(tmp_path / f"{name}_column.png").shape
        assert 0.9 * PAGE_WIDTH_IN <= page[1] / DPI <= PAGE_WIDTH_IN + 0.05, name
        assert 0.9 * COLUMN_WIDTH_IN <= column[1] / DPI <= COLUMN_WIDTH_IN + 0.05, name
        assert column[0] > 2 * page[0], name  # the modes stacked, not squeezed side by side
        assert (tmp_path / f"{name}_column.svg").stat().st_size > 5000
