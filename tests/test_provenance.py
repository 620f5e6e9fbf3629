"""Provenance: what a bench JSON or a report says about the code and the machine that made it."""

import os
import subprocess

import pytest

from bpm_control.provenance import git_state, package_versions, provenance


def _git(cwd, *args):
    subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True)


def test_the_commit_and_dirty_flag_are_read_from_the_tree(tmp_path):
    _git(tmp_path, "init", "-q")
    (tmp_path / "a.txt").write_text("one\n")
    _git(tmp_path, "add", "a.txt")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "one")
    head = subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert git_state(tmp_path) == {"commit": head, "dirty": False}
    (tmp_path / "a.txt").write_text("two\n")
    assert git_state(tmp_path) == {"commit": head, "dirty": True}


def test_outside_a_checkout_the_commit_is_unknown(tmp_path):
    assert git_state(tmp_path) == {"commit": None, "dirty": None}


def test_provenance_names_the_libraries_the_machine_and_the_times():
    p = provenance("2026-01-01T00:00:00+00:00")
    assert p["cpu_cores"] == os.cpu_count() and p["cpu_model"]
    assert p["started_utc"] == "2026-01-01T00:00:00+00:00" and p["ended_utc"] > p["started_utc"]
    assert p["packages"]["numpy"] and p["packages"]["dartpy"] and p["packages"]["daqp"]
    assert package_versions(("no-such-distribution",)) == {"no-such-distribution": None}


def test_the_bench_runs_pink_and_our_step_interleaved_and_reports_their_ratio(arm):
    pytest.importorskip("pink")
    from bpm_control.bench import bench_against_pink

    r = bench_against_pink(arm, 30)
    assert r["ours"]["n"] == r["pink_solve_ik"]["n"] == 30
    assert r["ours_over_pink_median"] == pytest.approx(
        r["ours"]["median_us"] / r["pink_solve_ik"]["median_us"]
    )
