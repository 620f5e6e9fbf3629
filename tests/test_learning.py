"""The reach env and the DDPG learner."""

import multiprocessing as mp
import time

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from point_mass import PointMassReach

from bpm_control.learning import ReachEnv
from bpm_control.learning.ddpg.ddpg import DDPG, DDPGConfig
from bpm_control.learning.ddpg.pretraining import checkpoint_path, pretrain

TINY = DDPGConfig(hidden=(32, 32), batch_size=32, learning_starts=20, buffer_size=5_000, ensemble_size=2)
SHORT_EPISODES = {"max_steps": 5}


def test_env_passes_the_gymnasium_checker():
    env = gym.make("bpm_control/Reach-v0")
    check_env(env.unwrapped, skip_render_check=True)


def test_env_step_runs_the_qp_layer_on_dart(arm):
    env = ReachEnv(arm=arm, seed=3)
    obs, info = env.reset(seed=3, options={"faults": "frozen:2"})
    q_frozen = env.plant.link_positions[1]
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(np.ones(8))
    assert env.plant.link_positions[1] == pytest.approx(q_frozen, abs=1e-9)  # the fault is physical
    assert reward == pytest.approx(-(info["position_error_m"] + 0.05 * info["orientation_error_rad"]))
    assert info["self_contacts"] == 0 and info["table_contacts"] == 0
    assert np.allclose(obs[8:11], env.observed_hand_pose()[0], atol=1e-6)  # the camera's latest frame
    assert np.linalg.norm(obs[8:11] - env.plant._measure(0, 0, 0).ee_pose[0]) < 0.05  # late and noisy
    assert "faults" not in info  # the injected faults are no observation (reports take them from the run)
    assert info["fault_belief"] is env.fault_belief and info["fault_belief"].locked[1]  # the belief saw it
    assert str(env.faults) == "frozen:2"
    env.reset(options={"faults": "none"})
    assert str(env.faults) == "none"


def test_env_seeding_gives_the_same_targets():
    a, b = ReachEnv(), ReachEnv()
    assert np.array_equal(a.reset(seed=7)[0], b.reset(seed=7)[0])
    assert not np.array_equal(a.reset(seed=8)[0], b.reset(seed=7)[0])


def test_bad_actions_are_refused():
    env = ReachEnv(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.full(8, np.nan))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="unknown fault mode"):
        env.reset(options={"faults": "broken:2"})


def test_stable_baselines3_trains_on_the_env(tmp_path):
    from stable_baselines3 import DDPG as SB3DDPG
    from stable_baselines3.common.logger import configure

    env = ReachEnv(max_steps=10)
    model = SB3DDPG("MlpPolicy", env, learning_starts=50, batch_size=32, seed=0, verbose=0)
    model.set_logger(configure(str(tmp_path), []))  # SB3's default logger makes a folder in /tmp
    model.learn(300)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == (8,) and np.all(np.abs(action) <= 1)


def test_ddpg_learns_the_point_mass_task():
    torch.set_num_threads(1)
    env = PointMassReach()
    agent = DDPG(
        4, 2, DDPGConfig(hidden=(64, 64), learning_starts=500, noise_sigma=0.2, ensemble_size=0), seed=0
    )
    agent.learn(env, 4000, progress=False)
    returns = []
    for episode in range(20):
        obs, _ = env.reset(seed=10_000 + episode)
        total, done = 0.0, False
        while not done:
            obs, r, terminated, truncated, _ = env.step(agent.act(obs))
            total += r
            done = terminated or truncated
        returns.append(total)
    random_return = -20 * 0.75  # ≈ mean distance of two uniform points in the square, never closed
    assert np.mean(returns) > 0.4 * random_return  # it closes most of the distance
    assert np.mean(returns) > -6.0


def test_save_load_round_trip_and_corrupt_files(tmp_path):
    agent = DDPG(4, 2, TINY, seed=1)
    agent.learn(PointMassReach(horizon=10), 60, progress=False)
    path = tmp_path / "agent.pt"
    agent.save(path)
    assert not list(tmp_path.glob(".*tmp"))  # the temp file was renamed away
    loaded = DDPG.load(path)
    obs = np.array([0.1, -0.2, 0.3, 0.4], np.float32)
    np.testing.assert_array_equal(agent.act(obs), loaded.act(obs))
    assert loaded.state.steps == 60 and loaded.buffer.size == 60
    (tmp_path / "corrupt.pt").write_bytes(path.read_bytes()[:100])
    with pytest.raises(ValueError, match="corrupt or unreadable checkpoint"):
        DDPG.load(tmp_path / "corrupt.pt")
    torch.save({"kind": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="is not a bpm_control.ddpg checkpoint"):
        DDPG.load(tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not found"):
        DDPG.load(tmp_path / "missing.pt")
    with pytest.raises(ValueError, match="observation must have shape"):
        agent.act(np.zeros(3))


def _pretrain_in_child(out: str, steps: int) -> None:
    pretrain(out, steps, seed=0, checkpoint_every=2, config=TINY, env_kwargs=SHORT_EPISODES, progress=False)


def test_pretrain_resumes_after_a_kill_without_losing_episodes(tmp_path):
    steps = 120  # 24 episodes of 5 steps
    whole = pretrain(
        tmp_path / "whole.pt",
        steps,
        seed=0,
        checkpoint_every=2,
        config=TINY,
        env_kwargs=SHORT_EPISODES,
        progress=False,
    )
    out = tmp_path / "killed.pt"
    child = mp.get_context("spawn").Process(target=_pretrain_in_child, args=(str(out), steps))
    child.start()
    deadline = time.time() + 120
    while time.time() < deadline:
        if checkpoint_path(out).exists() and DDPG.load(checkpoint_path(out)).state.steps >= 40:
            break
        time.sleep(0.05)
    child.kill()
    child.join()
    assert not out.exists()  # it really was cut off before the end
    resumed = pretrain(
        out, steps, seed=0, checkpoint_every=2, config=TINY, env_kwargs=SHORT_EPISODES, progress=False
    )
    assert [e["episode"] for e in resumed.state.episodes] == list(range(len(whole.state.episodes)))
    assert [e["return"] for e in resumed.state.episodes] == [e["return"] for e in whole.state.episodes]
    assert len(resumed.state.ensemble) == 2


@pytest.mark.parametrize("target", [[np.nan, 0.0, 0.05], [0.2, 0.0], "here", [3.0, 0.0, 0.05]])
def test_reset_refuses_a_bad_target(target):
    env = ReachEnv()
    with pytest.raises(ValueError, match="target"):
        env.reset(seed=0, options={"target": target})


def test_a_flipped_byte_in_a_checkpoint_is_refused(tmp_path):
    from bpm_control.learning.common.checkpoint import load_checkpoint, save_atomic

    path = tmp_path / "c.pt"
    save_atomic({"kind": "test", "weights": torch.arange(1000.0)}, path)
    assert load_checkpoint(path, "test")["weights"][999] == 999.0
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="fails its checksum"):
        load_checkpoint(path, "test")


def test_a_flipped_byte_in_the_shipped_policy_is_refused(tmp_path):
    from bpm_control.learning import load_pretrained
    from bpm_control.learning.ddpg.shipped import pretrained_path

    copy = tmp_path / "pi0.pt"
    data = bytearray(pretrained_path().read_bytes())
    copy.write_bytes(bytes(data))
    assert load_pretrained(copy).state.ensemble  # an intact copy loads
    data[len(data) // 3] ^= 0x10
    copy.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="fails its checksum"):
        load_pretrained(copy)


def test_checkpoints_respect_the_umask(tmp_path):
    import os

    from bpm_control.learning.common.checkpoint import save_atomic

    old = os.umask(0o022)
    try:
        save_atomic({"kind": "test"}, tmp_path / "c.pt")
    finally:
        os.umask(old)
    assert (tmp_path / "c.pt").stat().st_mode & 0o777 == 0o644


@pytest.mark.parametrize(
    "change, field",
    [
        ({"faults": "frozen:2"}, "faults"),
        ({"seed": 1}, "seed"),
        (
            {"config": DDPGConfig(hidden=(16, 16), batch_size=32, learning_starts=20, ensemble_size=2)},
            "config",
        ),
        ({"env_kwargs": {"max_steps": 6}}, "env"),
    ],
)
def test_pretrain_refuses_to_resume_a_checkpoint_made_with_other_settings(tmp_path, change, field):
    out = tmp_path / "p.pt"
    base = {"seed": 0, "config": TINY, "env_kwargs": SHORT_EPISODES}
    first = pretrain(out, 10, checkpoint_every=1, progress=False, **base).state.settings
    with pytest.raises(ValueError, match=f"{field}=.*--force-new"):
        pretrain(out, 20, checkpoint_every=1, progress=False, **{**base, **change})
    assert DDPG.load(checkpoint_path(out)).state.steps == 10  # the refused run changed nothing
    fresh = pretrain(out, 10, checkpoint_every=1, progress=False, force_new=True, **{**base, **change})
    assert 10 <= fresh.state.steps < 20 and fresh.state.settings[field] != first[field]
    assert DDPG.load(checkpoint_path(out)).state.settings == fresh.state.settings


def test_pretrain_refuses_another_init_policy(tmp_path):
    first = pretrain(tmp_path / "a.pt", 10, seed=0, config=TINY, env_kwargs=SHORT_EPISODES, progress=False)
    other = pretrain(tmp_path / "b.pt", 10, seed=1, config=TINY, env_kwargs=SHORT_EPISODES, progress=False)
    out = tmp_path / "warm.pt"
    pretrain(out, 10, init=first, config=TINY, env_kwargs=SHORT_EPISODES, progress=False)
    with pytest.raises(ValueError, match="init="):
        pretrain(out, 20, init=other, config=TINY, env_kwargs=SHORT_EPISODES, progress=False)
    resumed = pretrain(
        out, 20, init=tmp_path / "a.pt", config=TINY, env_kwargs=SHORT_EPISODES, progress=False
    )
    assert resumed.state.steps == 20  # the same policy given as a file resumes


def test_the_policy_and_the_estimator_see_the_same_camera_frames(arm, monkeypatch):
    from bpm_control.estimation import Camera
    from bpm_control.estimation.fault_estimator import FaultEstimator
    from bpm_control.learning.tasks.layout import OBS

    taken, weighed = [], []
    observe, update = Camera.observe, FaultEstimator.update

    def recording_observe(self, measurement):
        frame = observe(self, measurement)
        taken.append(frame)
        return frame

    def recording_update(self, measurement, command, frame=None):
        weighed.append(frame)
        return update(self, measurement, command, frame=frame)

    monkeypatch.setattr(Camera, "observe", recording_observe)
    monkeypatch.setattr(FaultEstimator, "update", recording_update)
    # at the policy rate and on time, so that frames and periods line up one to one
    camera = Camera(0.05, 0.002, 0.02, latency_frames=0, drop_probability=0.0, seed=3)
    env = ReachEnv(arm=arm, faults="offset:3@30", camera=camera)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        obs, *_ = env.step(np.zeros(env.action_space.shape))
    frames = [f for f in taken if f is not None]
    # one frame per policy period, each taken once and weighed once by the estimator
    assert len(taken) == 1 + 3 * env.inner_steps and len(frames) == 4
    assert [f for f in weighed if f is not None] == frames[:-1]  # the last one is weighed next step
    # the observation carries the newest frame, noise and all, not the true pose
    assert np.allclose(OBS.hand_position(obs), frames[-1].position, atol=1e-6)
    true_position = env.last_measurement.ee_pose[0]
    assert 1e-5 < np.linalg.norm(OBS.hand_position(obs) - true_position) < 0.02
    assert np.allclose(OBS.hand_quaternion(obs), frames[-1].quaternion, atol=1e-6)
