"""`--tensorboard DIR`: each episode's numbers as TensorBoard scalars, read back from the event files."""

import json
import sys

import numpy as np
import pytest

from bpm_control.cli import main
from bpm_control.learning.common.scalars import Scalars
from bpm_control.learning.ddpg.ddpg import DDPGConfig
from bpm_control.learning.ddpg.pretraining import pretrain

TINY = DDPGConfig(hidden=(32, 32), batch_size=32, learning_starts=20, buffer_size=5_000, ensemble_size=2)


def _scalars(log_dir) -> dict[str, list[tuple[int, float]]]:
    """Every scalar tag in `log_dir`'s event files, as (step, value) pairs."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(log_dir))
    events.Reload()
    return {tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def test_pretrain_writes_every_episode_at_its_env_step(tmp_path):
    with Scalars(tmp_path / "tb") as scalars:
        agent = pretrain(
            tmp_path / "p.pt",
            60,
            seed=0,
            config=TINY,
            env_kwargs={"max_steps": 5},
            progress=False,
            scalars=scalars,
        )
    written = _scalars(tmp_path / "tb")
    episodes = agent.state.episodes
    steps = np.cumsum([e["steps"] for e in episodes])
    assert [s for s, _ in written["pretrain/return"]] == steps.tolist()
    np.testing.assert_allclose(
        [v for _, v in written["pretrain/return"]], [e["return"] for e in episodes], rtol=1e-6
    )
    assert [v for _, v in written["pretrain/success"]] == [float(e["success"]) for e in episodes]
    # the mean losses of every episode with updates in it (from env step 20 on)
    losses = written["pretrain/critic_loss"]
    assert [s for s, _ in losses] == [int(s) for s in steps if s >= TINY.learning_starts]
    assert all(np.isfinite(v) and v >= 0 for _, v in losses)


def test_adapt_writes_its_episodes_and_evaluations(tmp_path, capsys):
    argv = ["adapt", "--fault", "frozen:2", "--method", "pi0", "--episodes", "2", "--eval-episodes", "1"]
    assert main([*argv, "--tensorboard", str(tmp_path / "tb"), "--json"]) == 0
    run = json.loads(capsys.readouterr().out)
    written = _scalars(tmp_path / "tb")
    assert [s for s, _ in written["adapt/position_error_m"]] == [0, 1]
    np.testing.assert_allclose(
        [v for _, v in written["adapt/position_error_m"]],
        [e["position_error_m"] for e in run["episodes"]],
        rtol=1e-6,
    )
    assert written["eval/success_rate"] == [(2, run["eval_after"]["2"])]
    assert written["eval/self_contacts"][0][1] == run["eval_self_contacts"]


def test_without_the_package_it_is_one_error_naming_the_directory(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # import fails as if not installed
    with pytest.raises(ValueError, match="tensorboard package is not installed"):
        Scalars(tmp_path / "tb")
    argv = [
        "pretrain",
        "--steps",
        "10",
        "--out",
        str(tmp_path / "p.pt"),
        "--tensorboard",
        str(tmp_path / "tb"),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--tensorboard" in err and str(tmp_path / "tb") in err
    assert not any(tmp_path.iterdir())  # nothing written


def test_no_directory_writes_nothing(tmp_path):
    scalars = Scalars(None)
    assert not scalars.enabled and scalars.record("x", {"a": 1.0}, 0) == []
