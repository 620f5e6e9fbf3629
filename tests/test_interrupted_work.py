"""Interrupted long work keeps what finished; resume refuses what it cannot verify; OS errors are one line."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bpm_control.cli import main
from bpm_control.learning.common.seeds import split_seeds

ROOT = Path(__file__).resolve().parents[1]


def evaluate_args(
    out: Path, seeds: int = 1, eval_episodes: int = 1, methods: str = "pi0", *extra: str
) -> list[str]:
    """`evaluate` on frozen degree 1 with π0-like cheap runs (no adaptation episodes), one worker."""
    return [
        *f"evaluate --modes frozen --degrees 1 --seeds {seeds} --methods {methods} --episodes 0 "
        f"--eval-episodes {eval_episodes} --workers 1 --out".split(),
        str(out),
        *extra,
        "--json",
    ]


def _cli(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "bpm_control.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=ROOT,
    )


def _recorded(report: Path) -> list[dict]:
    try:
        return json.loads(report.read_text())["runs"]
    except (FileNotFoundError, json.JSONDecodeError):
        return []


def _wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def _stop(child: subprocess.Popen, signum: int) -> tuple[float, str]:
    """Signal a running child: (seconds until it exited, its stderr)."""
    assert child.poll() is None, child.communicate()
    t = time.monotonic()
    child.send_signal(signum)
    _, err = child.communicate(timeout=30)
    return time.monotonic() - t, err.decode()


def test_evaluate_stops_on_sigint_within_seconds_and_resumes_without_repeating_a_run(tmp_path):
    report = tmp_path / "report.json"
    child = _cli(*evaluate_args(tmp_path, seeds=4, eval_episodes=3))
    try:
        _wait_for(lambda: _recorded(report) or child.poll() is not None, 120, "the first recorded run")
        stopped_in, text = _stop(child, signal.SIGINT)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 130, text
    assert stopped_in <= 5.0, stopped_in
    assert "Traceback" not in text
    kept = _recorded(report)
    assert 1 <= len(kept) < 4
    assert (
        f"interrupted: {len(kept)} of 4 runs recorded in {report}; rerun the same command to resume" in text
    )
    assert main(evaluate_args(tmp_path, seeds=4, eval_episodes=3)) == 0
    final = _recorded(report)
    assert sorted(r["seed"] for r in final) == split_seeds("dev", 4)
    for run in kept:  # the finished runs were kept as they were, not run again
        assert run in final


def test_pretrain_checkpoints_the_finished_episodes_on_sigterm(tmp_path):
    out = tmp_path / "pi.pt"
    stale = tmp_path / ".pi.train.pt.abc.tmp"  # a killed run's half-written checkpoint
    stale.write_bytes(b"half")
    child = _cli("pretrain", "--steps", "100000", "--out", str(out), "--checkpoint-every", "1000", "--json")
    checkpoint = tmp_path / "pi.train.pt"
    try:
        time.sleep(6.0)  # imports, then a few episodes (none checkpointed: every 1000)
        assert not stale.exists()
        stopped_in, text = _stop(child, signal.SIGTERM)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 143, text
    assert stopped_in <= 5.0 and "Traceback" not in text
    assert checkpoint.is_file()
    assert "episodes (" in text and f"checkpointed in {checkpoint}; rerun the same command to resume" in text


def _tiny_report(tmp_path: Path) -> Path:
    assert main(evaluate_args(tmp_path)) == 0
    return tmp_path / "report.json"


def test_a_report_missing_a_setting_is_refused_naming_it(tmp_path, capsys):
    path = _tiny_report(tmp_path)
    report = json.loads(path.read_text())
    del report["config"]["eval_episodes"]
    path.write_text(json.dumps(report))
    code = main(evaluate_args(tmp_path, eval_episodes=2))
    assert code == 2
    assert "report.json records no 'eval_episodes' setting" in capsys.readouterr().err
    assert json.loads(path.read_text()) == report  # untouched


def test_a_corrupt_report_is_refused_before_any_prior_is_trained(tmp_path, capsys):
    (tmp_path / "report.json").write_text("{half a report")
    t = time.monotonic()
    code = main(
        [
            "evaluate",
            "--modes",
            "frozen",
            "--degrees",
            "1",
            "--seeds",
            "1",
            "--methods",
            "bpm",
            "--out",
            str(tmp_path),
            "--json",
        ]
    )
    assert code == 2 and time.monotonic() - t < 10
    assert "is not a readable report" in capsys.readouterr().err
    assert not (tmp_path / "library").exists() or not list((tmp_path / "library").glob("*.pt"))


def test_force_new_sets_an_unreadable_report_aside(tmp_path):
    (tmp_path / "report.json").write_text("{half a report")
    assert main(evaluate_args(tmp_path, 1, 1, "pi0", "--force-new")) == 0
    backups = list(tmp_path.glob("report.json.bak-*"))
    assert len(backups) == 1 and backups[0].read_text() == "{half a report"
    assert len(json.loads((tmp_path / "report.json").read_text())["runs"]) == 1


def test_an_output_that_cannot_be_written_is_one_line_and_the_report_stays(tmp_path, capsys):
    path = _tiny_report(tmp_path)
    before = path.read_text()
    capsys.readouterr()
    for name in ("learning_curves.png", "claims.md"):
        (tmp_path / name).unlink()
        (tmp_path / name).mkdir()  # EISDIR: a figure's path is a directory
        code = main(evaluate_args(tmp_path))
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 1 and len(err) == 1 and err[0].startswith("bpm-control: error: ") and name in err[0], (
            err
        )
        assert json.loads(path.read_text())["runs"] == json.loads(before)["runs"]
        (tmp_path / name).rmdir()


def test_leave_one_out_that_removes_every_prior_says_so(tmp_path):
    from bpm_control.campaign.run import run_adaptation
    from bpm_control.learning.bpm.library import PriorEntry, PriorLibrary
    from bpm_control.models import FaultSet

    library = PriorLibrary(tmp_path)
    library.add(PriorEntry("frozen-4", "frozen:4", "pretrained", 10, 0, "0" * 64, 0.0))
    with pytest.raises(ValueError, match="leave-one-out removed every prior of the library"):
        run_adaptation("bpm", FaultSet.parse("frozen:4"), 1, eval_episodes=1, progress=False, library=library)


@pytest.mark.skipif(not hasattr(os, "getuid") or os.getuid() == 0, reason="root may write anywhere")
def test_an_unwritable_directory_is_refused_before_the_work(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        code = main(evaluate_args(locked / "campaign"))
    finally:
        locked.chmod(0o700)
    assert code == 2 and "is not writable" in capsys.readouterr().err
