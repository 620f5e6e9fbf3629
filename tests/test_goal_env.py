"""`bpm_control/ReachGoal-v0`: the goal-env conventions, so SB3's HER trains it without a wrapper."""

import gymnasium as gym
import numpy as np
import pytest

import bpm_control.learning  # noqa: F401  (registers the envs)


def test_goal_env_passes_the_checker_and_has_a_time_limit():
    from gymnasium.utils.env_checker import check_env

    env = gym.make("bpm_control/ReachGoal-v0")
    assert env.spec.max_episode_steps == 50 and gym.spec("bpm_control/Reach-v0").max_episode_steps == 50
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"observation", "achieved_goal", "desired_goal"} and obs["observation"].shape == (15,)


def test_compute_reward_matches_the_env_reward_on_300_transitions():
    env = gym.make("bpm_control/ReachGoal-v0").unwrapped
    rng = np.random.default_rng(0)
    achieved, desired, infos, rewards = [], [], [], []
    obs, _ = env.reset(seed=1)
    while len(rewards) < 300:
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 8))
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        infos.append(info)
        rewards.append(reward)
        if terminated or truncated:
            obs, _ = env.reset(seed=len(rewards))
    batch = env.compute_reward(np.array(achieved), np.array(desired), infos)
    np.testing.assert_allclose(batch, rewards, rtol=1e-5, atol=1e-6)
    assert env.compute_reward(achieved[0], desired[0], infos[0]) == pytest.approx(rewards[0], rel=1e-5)
    # relabelled with the goal it reached, a transition earns the best reward there is
    np.testing.assert_allclose(
        env.compute_reward(np.array(achieved), np.array(achieved), None), 0.0, atol=1e-7
    )
    assert env.compute_reward(achieved[0], desired[0], {}) == pytest.approx(
        rewards[0], rel=1e-5
    )  # infos unused


@pytest.mark.slow  # training (SB3 SAC with HER), behind `slow` with the other training runs
def test_sb3_her_with_sac_trains_the_goal_env_unchanged(tmp_path):
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.logger import configure

    env = gym.make("bpm_control/ReachGoal-v0")
    model = SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=200,
        batch_size=64,
        seed=0,
        verbose=0,
    )
    model.set_logger(configure(str(tmp_path), []))  # SB3's default logger makes a folder in /tmp
    model.learn(2_000)
    assert model.num_timesteps == 2_000 and model.replay_buffer.size() > 0
    obs, _ = env.reset(seed=3)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == (8,) and np.all(np.abs(action) <= 1)


def test_rgb_array_frames_have_the_declared_shape_and_follow_the_arm():
    from bpm_control.learning.tasks.render import FRAME_SIZE

    env = gym.make("bpm_control/Reach-v0", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (*FRAME_SIZE, 3) and first.dtype == np.uint8
    for _ in range(10):
        env.step(np.full(8, 0.8))
    moved = env.render()
    assert (first != moved).any(axis=2).sum() > 500  # the arm's pixels moved
    assert (moved != 255).any(axis=2).sum() > 5000  # and there is an arm (and table) to see
    from bpm_control.learning import ReachEnv

    with pytest.raises(ValueError, match="render_mode='human'"):
        ReachEnv(render_mode="human")


def test_stable_baselines3s_checker_passes_on_the_goal_env():
    """SB3's checker recomputes each step's reward with compute_reward on the returned goals."""
    from stable_baselines3.common.env_checker import check_env

    check_env(gym.make("bpm_control/ReachGoal-v0").unwrapped, warn=False)


@pytest.mark.parametrize("env_id", ["bpm_control/Reach-v0", "bpm_control/ReachGoal-v0"])
def test_max_episode_steps_given_to_make_is_the_episode_length(env_id):
    env = gym.make(env_id, max_episode_steps=60)
    env.reset(seed=0)
    steps, done = 0, False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.zeros(8, np.float32))  # stays put: no success
        steps, done = steps + 1, terminated or truncated
    assert steps == 60 and truncated and not terminated


@pytest.mark.parametrize("env_id", ["bpm_control/Reach-v0", "bpm_control/ReachGoal-v0"])
def test_observations_stay_within_finite_bounds_under_offsets(env_id):
    env = gym.make(env_id, faults="offset:2@45+offset:6@-45")
    spaces = (
        env.observation_space.spaces.values()
        if isinstance(env.observation_space, gym.spaces.Dict)
        else [env.observation_space]
    )
    assert all(np.isfinite(s.low).all() and np.isfinite(s.high).all() for s in spaces)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(30):
        assert env.observation_space.contains(obs)
        obs, *_ = env.step(rng.uniform(-1, 1, 8).astype(np.float32))


def test_the_goal_env_renders_the_arm():
    from bpm_control.learning.tasks.render import FRAME_SIZE

    env = gym.make("bpm_control/ReachGoal-v0", render_mode="rgb_array")
    assert env.unwrapped.metadata["render_modes"] == ["rgb_array"]
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (*FRAME_SIZE, 3) and frame.dtype == np.uint8 and frame.std() > 0


def test_record_video_writes_a_playable_mp4_of_the_arm(tmp_path):
    """Gymnasium's RecordVideo on the reach env (the `video` extra: moviepy) writes an MP4 whose
    frames show the arm moving."""
    import imageio.v3 as iio
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make("bpm_control/Reach-v0", render_mode="rgb_array", max_episode_steps=15),
        str(tmp_path),
        episode_trigger=lambda episode: episode == 0,
        disable_logger=True,
    )
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 8).astype(np.float32))
        done = terminated or truncated
    env.close()
    (video,) = tmp_path.glob("*.mp4")
    frames = np.stack(list(iio.imiter(video)))
    assert len(frames) >= 10 and frames.shape[-1] == 3
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5  # the arm moved


def test_a_render_caption_is_written_on_the_frame():
    from bpm_control.learning.tasks.reach_env import ReachEnv

    env = ReachEnv(render_mode="rgb_array")
    env.reset(seed=0)
    plain = env.render()
    env.render_caption = "π0 · offset:5@45"
    captioned = env.render()
    top_left = (slice(0, 40), slice(0, 240))
    assert np.abs(captioned[top_left].astype(int) - plain[top_left].astype(int)).sum() > 1000
    rest = (slice(60, None), slice(None))
    assert np.array_equal(captioned[rest], plain[rest])  # the arm's picture itself is unchanged
