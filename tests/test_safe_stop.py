"""The real arm stops safely however the process ends, and the driver reads the servos' state."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from dynamixel_emulator import paper_arm_bus

from bpm_control.hardware import BusError, DynamixelPlant, safe_stop
from bpm_control.hardware.servos import MX106_P2
from bpm_control.sim import Command

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def bus():
    b = paper_arm_bus()
    yield b
    b.close()


def _sync_writes(bus) -> int:
    return sum(1 for entry in list(bus.log) if entry[1] == "sync_write")


def _wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_stop_signal_mid_motion_turns_every_servo_off(signum):
    """`bpm-control demo --plant dynamixel` signalled while the arm moves: the handler holds, turns
    every servo's torque off (read back), says so in one line, and exits 128 + n."""
    bus = paper_arm_bus()
    rng = np.random.default_rng(int(signum))
    env = {**os.environ, "PYTHONPATH": str(ROOT / "tests") + os.pathsep + os.environ.get("PYTHONPATH", "")}
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "bpm_control.cli",
            "demo",
            "--plant",
            "dynamixel",
            "--port",
            bus.port,
            "--seed",
            "1",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        cwd=ROOT,
    )
    try:
        _wait_for(
            lambda: all(s.torque() for s in bus.servos.values()) or child.poll() is not None,
            60,
            "torque on every servo",
        )
        assert child.poll() is None, child.communicate()
        # the reset sends three sync writes (one goal per servo each); then the episode's periods
        period = int(rng.integers(3, 30))
        _wait_for(
            lambda: _sync_writes(bus) >= 8 * (3 + period) or child.poll() is not None,
            60,
            f"control period {period} of the reach",
        )
        assert child.poll() is None, child.communicate()
        child.send_signal(signum)
        _, err = child.communicate(timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
        bus.close()
    text = err.decode()
    assert child.returncode == 128 + int(signum), text
    assert [sid for sid, s in bus.servos.items() if s.torque()] == []
    assert "Traceback" not in text
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1 and signal.Signals(signum).name in lines[0]
    assert "torque off confirmed on joints [1, 2, 3, 4, 5, 6, 7, 8]" in lines[0]


def test_servos_torqued_on_before_open_are_read_and_turned_off_by_close(bus):
    for s in bus.servos.values():  # an earlier process left the arm torqued on
        s.table[s.torque_address] = 1
    plant = DynamixelPlant(bus.port, realtime=False)
    assert plant.torque_at_open == {sid: True for sid in range(1, 9)}
    goals = {sid: s.goal() for sid, s in bus.servos.items()}
    for call in (plant.step, lambda: plant.apply(Command(q_des=np.full(8, 0.3)))):
        with pytest.raises(RuntimeError, match=r"before reset\(\).*nothing was written"):
            call()
    assert {sid: s.goal() for sid, s in bus.servos.items()} == goals
    assert not [entry for entry in bus.log if entry[1] in ("write", "sync_write")]
    plant.close()  # no reset: it still turns off what reads on
    assert [sid for sid, s in bus.servos.items() if s.torque()] == []
    assert plant.last_stop.torque_off == list(range(1, 9)) and plant.last_stop.unconfirmed == []


def test_a_failed_reset_reports_only_what_read_back_confirmed(bus):
    for s in bus.servos.values():
        s.table[s.torque_address] = 1
    plant = DynamixelPlant(bus.port, realtime=False)
    bus.deaf_to_writes = {3}  # servo 3 answers reads but no write reaches it
    bus.drop_reads = 10_000  # after the scan no read answers: the reset fails with a bus error
    with pytest.raises(BusError) as err:
        plant.reset()
    # nothing could be read back, so nothing is claimed: no joint is named as safe
    assert err.value.safe == [] and set(err.value.unsafe) == set(range(1, 9))
    bus.drop_reads = 0
    plant.close()
    assert plant.last_stop.unconfirmed == [3] and bus.servos[3].torque() == 1


def _mixed_config(tmp_path) -> str:
    from importlib import resources

    text = (resources.files("bpm_control.hardware") / "default_arm.toml").read_text()
    path = tmp_path / "mixed.toml"
    path.write_text(text.replace('model = "MX-106"', 'model = "MX-106(2.0)"'))
    return str(path)


def test_a_protocol_2_hardware_alert_holds_that_servo_and_names_it(tmp_path):
    bus = paper_arm_bus(p2_joints=(1, 2, 3))
    try:
        plant = DynamixelPlant(bus.port, config=_mixed_config(tmp_path), realtime=False)
        plant.reset()
        m = plant.step()
        assert set(m.servo_health) == set(range(1, 9))
        for health in m.servo_health.values():  # load, voltage, temperature for both protocols
            assert set(health) == {"load_percent", "voltage_v", "temperature_c"}
            assert health["voltage_v"] == pytest.approx(12.0) and health["temperature_c"] == 36.0
        before = bus.servos[2].goal()
        bus.servos[2].hardware_alert(0x20)  # overload, behind the status packets' alert flag
        q = np.zeros(8)
        q[1] = 0.8
        plant.apply(Command(q_des=q))
        with pytest.raises(
            BusError,
            match=r"servo 2 \(joint 2\) reports hardware_alert, overload; "
            r"safe state 'hold' confirmed by read-back on joints \[2\]",
        ):
            plant.step()
        # the alert shows in the status read that follows the period's sync write; the hold then
        # puts the goal back at where the servo was read, short of the commanded 0.8 rad
        # (how far it got toward 0.8 rad before that read depends on the emulator thread's timing:
        # 42 and 64 ticks of the 521 on a machine with five jobs on two cores; short of halfway)
        servo = bus.servos[2]
        time.sleep(0.5)  # the servo's lag settles on the hold goal
        commanded = MX106_P2.rad_to_ticks(0.8)
        assert abs(servo.goal() - before) <= 0.5 * abs(commanded - before)
        assert abs(servo.goal() - servo.position) <= 2
        plant.close()
        assert [sid for sid, s in bus.servos.items() if s.torque()] == []
    finally:
        bus.close()


def test_protocol_2_health_reads_signed_load(tmp_path):
    bus = paper_arm_bus(p2_joints=(1, 2, 3))
    try:
        bus.servos[1].table[126:128] = (-250 & 0xFFFF).to_bytes(2, "little")  # −25.0 % load
        plant = DynamixelPlant(bus.port, config=_mixed_config(tmp_path), realtime=False)
        m = plant.reset()
        assert m.servo_health[1]["load_percent"] == pytest.approx(-25.0)
        assert abs(m.q[0]) < math.radians(0.1)
        plant.close()
    finally:
        bus.close()


def test_the_safe_stop_handlers_are_restored_at_close(bus):
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)}
    plant = DynamixelPlant(bus.port, realtime=False)
    assert all(signal.getsignal(s) is safe_stop._on_signal for s in before)
    plant.close()  # (another test's plant left open keeps them installed: then `before` is ours too)
    assert {s: signal.getsignal(s) for s in before} == before


def test_the_reach_env_runs_on_the_bus_with_the_driver_defaults():
    """`ReachEnv(plant=DynamixelPlant(port))` as documented: the default period divides the policy
    period, and π0 reaches through the QP layer on servos that droop under the arm's weight."""
    from bpm_control.learning import ReachEnv, load_pretrained

    bus = paper_arm_bus(load=True)
    agent = load_pretrained()
    try:
        with DynamixelPlant(bus.port) as plant:
            env = ReachEnv(plant=plant)
            assert env.inner_steps * plant.dt == pytest.approx(env.config.policy_dt)
            obs, info = env.reset(seed=2)
            done = False
            while not done:
                obs, _, terminated, truncated, info = env.step(agent.act(obs))
                done = terminated or truncated
    finally:
        bus.close()
    assert info["position_error_m"] <= 0.03, info  # a loaded machine may lag the real-time servos
    assert [sid for sid, s in bus.servos.items() if s.torque()] == []


CHILD = """
import sys
import numpy as np
from bpm_control.hardware import DynamixelPlant
from bpm_control.sim import Command

plant = DynamixelPlant(sys.argv[1], dt=0.01)
plant.reset()
for k in range(20):
    plant.apply(Command(q_des=np.full(8, 0.01 * k), dq_des=np.full(8, 1.0)))
    plant.step()
if sys.argv[2] == "raise":
    raise RuntimeError("the user's code failed")
"""


@pytest.mark.parametrize("ending", ["raise", "exit"])
def test_an_uncaught_exception_or_a_normal_exit_without_close_turns_every_servo_off(ending, tmp_path):
    """atexit, the second line: user code that never calls close() still leaves the arm limp."""
    bus = paper_arm_bus()
    script = tmp_path / "child.py"
    script.write_text(CHILD)
    try:
        done = subprocess.run(
            [sys.executable, str(script), bus.port, ending], capture_output=True, timeout=60, cwd=ROOT
        )
    finally:
        bus.close()
    assert done.returncode == (1 if ending == "raise" else 0), done.stderr.decode()
    assert all(s.torque() == 0 for s in bus.servos.values())
    assert {sid for sid, value in bus.torque_writes() if value == 0} == set(range(1, 9))
