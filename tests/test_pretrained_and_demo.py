"""The shipped π0, the demo, and the hardware reach on the emulated bus."""

import json

import numpy as np

from bpm_control.cli import main
from bpm_control.learning import ReachEnv, load_pretrained


def test_pretrained_policy_acts_deterministically_and_has_its_ensemble():
    a, b = load_pretrained(), load_pretrained()
    obs, _ = ReachEnv().reset(seed=3)
    assert np.array_equal(a.act(obs), b.act(obs))
    assert np.array_equal(a.act(obs), a.act(obs))
    assert len(a.state.ensemble) == 5 and a.buffer.size == 0


def test_pretrained_policy_reaches(arm):
    agent = load_pretrained()
    env = ReachEnv(arm=arm)
    successes = 0
    for k in range(5):
        obs, _ = env.reset(seed=50_000 + k)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            done = terminated or truncated
        successes += info["is_success"]
        assert info["self_contacts"] == 0 and info["table_contacts"] == 0
    assert successes >= 4


def test_demo_writes_its_json_and_png(tmp_path, capsys):
    assert (
        main(
            [
                "demo",
                "--fault",
                "frozen:4",
                "--episodes",
                "1",
                "--eval-episodes",
                "2",
                "--out",
                str(tmp_path),
                "--json",
            ]
        )
        == 0
    )
    report = json.loads((tmp_path / "demo.json").read_text())
    assert report["faults"] == "frozen:4" and len(report["before"]["errors_m"]) == 2
    assert (tmp_path / "demo.png").stat().st_size > 5000
    assert "grasp" in report and isinstance(report["grasp"]["lifted"], bool)
    from bpm_control.provenance import git_state

    assert report["provenance"]["commit"] == git_state()["commit"] and report["provenance"]["cpu_cores"] >= 1
    import imageio.v3 as iio

    frames = iio.imread(tmp_path / "demo.gif", index=None)  # before | after, side by side
    assert frames.ndim == 4 and frames.shape[0] >= 3 and frames.shape[2] == 2 * frames.shape[1]
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).sum() > 0  # the arm moved


def test_hardware_reach_on_the_emulated_bus():
    from dynamixel_emulator import paper_arm_bus

    from bpm_control.demo import hardware_reach

    bus = paper_arm_bus(load=True)  # servos that droop under the arm's weight, like the real ones
    try:
        result = hardware_reach(bus.port, seed=1)  # in real time: the emulated servos move on the clock
    finally:
        bus.close()
    assert result["error_m"] <= 0.03, result  # measured 1.4 cm (success); a loaded machine may lag
    assert result["hand_pose_source"] == "encoder_fk"
    assert set(result["servo_health"]) == set(range(1, 9))  # load, voltage, temperature per servo
    assert any(inst == "sync_write" for (_, inst, *_) in bus.log)


def test_hardware_demo_fails_loudly_when_it_misses(capsys):
    from dynamixel_emulator import paper_arm_bus

    bus = paper_arm_bus()
    bus.deaf_to_sync = {1}  # the base servo never takes a goal: the hand cannot swing to the target
    try:
        code = main(["demo", "--plant", "dynamixel", "--port", bus.port, "--seed", "1"])
    finally:
        bus.close()
    out = capsys.readouterr()
    assert code == 1 and "MISSED" in out.out and "cm from the target" in out.err


def test_demo_picks_a_fault_pi0_fails_on_and_deploys_no_worse_after_bpm(tmp_path):
    from bpm_control.demo import SCREEN_MAX_SUCCESS, bpm_demo

    report = bpm_demo(seed=0, out=tmp_path, progress=False)
    assert report["screened"][-1]["faults"] == report["faults"]
    assert report["screened"][-1]["pi0_success"] <= SCREEN_MAX_SUCCESS
    # BPM's filter keeps what it deploys at least as good as π0 on the same targets (a repair within
    # ten episodes is not something BPM does reliably: docs/experiments.md)
    assert report["after_success"] >= report["before_success"], report
    assert report["contacts_after"] == {"self": 0, "table": 0}
    saved = json.loads((tmp_path / "demo.json").read_text())
    assert saved["before_success"] == report["before_success"] and "lift_height_m" in saved["grasp"]
