"""The Dynamixel plant on an emulated bus: units, packets, limits, faults, bus failures, safe state."""

import math
import time

import numpy as np
import pytest
from dynamixel_emulator import crc16, p1_checksum, p1_packet, p2_packet, paper_arm_bus

from bpm_control.hardware import AX12A, MX106, MX106_P2, BusError, DynamixelPlant, load_config
from bpm_control.sim import HOME, Command, DartPlant, FaultSet


@pytest.fixture
def bus():
    b = paper_arm_bus()
    yield b
    b.close()


def settle(plant, q, steps=40):
    plant.apply(Command(q_des=q, dq_des=np.full(8, 2.0)))
    m = None
    for _ in range(steps):
        m = plant.step()
    return m


@pytest.mark.parametrize("model", [AX12A, MX106, MX106_P2])
def test_unit_conversions_round_trip(model):
    for tick in range(model.ticks):
        assert model.rad_to_ticks(model.ticks_to_rad(tick)) == tick
    resolution = math.radians(model.span_deg / (model.ticks - 1))
    for angle in np.linspace(model.lower_rad, model.upper_rad, 101):
        assert abs(model.ticks_to_rad(model.rad_to_ticks(angle)) - angle) <= resolution / 2 + 1e-12
    assert model.rad_to_ticks(10.0) == model.ticks - 1 and model.rad_to_ticks(-10.0) == 0


def test_packets_match_the_e_manual_examples():
    # Protocol 1.0: read the internal temperature of ID 1 and its status reply (32 °C)
    assert p1_packet(1, 0x02, bytes([0x2B, 0x01])) == bytes.fromhex("FFFF0104022B01CC")
    assert p1_packet(1, 0x00, bytes([0x20])) == bytes.fromhex("FFFF01030020DB")
    assert p1_checksum(bytes([1, 4, 2, 0x2B, 1])) == 0xCC
    # Protocol 2.0: ping ID 1
    assert p2_packet(1, 0x01) == bytes.fromhex("FFFFFD0001030001194E")
    assert crc16(bytes.fromhex("FFFFFD00010300" + "01")) == 0x4E19


def test_goal_angles_arrive_as_the_right_register_values(bus):
    plant = DynamixelPlant(bus.port, realtime=False)
    plant.reset()
    q = np.zeros(8)
    q[1], q[3] = 0.5, 0.5  # joint 2 (MX-106), joint 4 (AX-12A)
    q[7] = 0.01
    plant.apply(Command(q_des=q))
    plant.step()
    mx = round(2048 + math.degrees(0.5) * 4095 / 360)
    ax = round(512 + math.degrees(0.5) * 1023 / 300)
    assert bus.servos[2].goal() == mx == 2374
    assert bus.servos[4].goal() == ax == 610
    plant.close()


def test_limits_clip_before_anything_is_sent(bus, arm):
    plant = DynamixelPlant(bus.port, realtime=False)
    plant.reset()
    q = np.zeros(8)
    q[4] = 3.0  # past joint 5's +150° limit
    q[0] = -5.0  # past joint 1's −175°
    plant.apply(Command(q_des=q))
    plant.step()
    assert bus.servos[5].goal() == AX12A.rad_to_ticks(arm.upper[4])
    assert bus.servos[1].goal() == MX106.rad_to_ticks(arm.lower[0])
    writes = [v for (_, inst, sid, addr, v) in bus.log if inst == "sync_write" and sid == 5 and addr == 30]
    assert max(int.from_bytes(v[:2], "little") for v in writes) <= AX12A.rad_to_ticks(arm.upper[4])
    plant.close()


def test_reach_on_the_bus_ends_where_dart_kinematics_puts_the_commands(bus, arm):
    plant = DynamixelPlant(bus.port, dt=0.01, realtime=True)
    plant.reset()
    m = settle(plant, HOME, steps=150)  # the emulated servos keep their moving speed (2 rad/s)
    dart = DartPlant(arm, with_object=False)
    ee = dart.skeleton.getBodyNode(arm.ee_frame)
    dart.skeleton.setPositions(HOME)
    commanded = ee.getWorldTransform().translation().copy()
    dart.skeleton.setPositions(np.clip(m.q, arm.lower, arm.upper))
    reached = ee.getWorldTransform().translation().copy()
    assert np.linalg.norm(reached - commanded) <= 0.02
    plant.close()


def test_timeouts_are_retried_then_the_arm_is_held(bus):
    plant = DynamixelPlant(bus.port, realtime=False)
    plant.reset()
    bus.drop = 2  # fewer than the retries: recovered silently
    plant.step()
    bus.drop = 1 + 4  # the sync write, then every try (1 + 3 retries) of the first read
    with pytest.raises(BusError, match="no status packet.*safe state 'hold'"):
        plant.step()
    held = [sid for (_, inst, sid, addr, _) in bus.log[-8:] if inst == "write" and addr == 30]
    assert sorted(held) == list(range(1, 9))  # every servo told to hold where it is
    plant.close()


def test_corrupt_packets_lead_to_a_torque_off_stop(bus, tmp_path):
    text = (
        load_config.__globals__["resources"]
        .files("bpm_control.hardware")
        .joinpath("default_arm.toml")
        .read_text()
    )
    path = tmp_path / "arm.toml"
    path.write_text(text.replace('safe_state = "hold"', 'safe_state = "torque_off"'))
    plant = DynamixelPlant(bus.port, config=str(path), realtime=False)
    plant.reset()
    bus.corrupt = 4
    with pytest.raises(BusError, match="Incorrect status packet"):
        plant.step()
    assert sorted(sid for sid, v in bus.torque_writes() if v == 0) == list(range(1, 9))
    plant.close()


def test_close_leaves_the_safe_state_even_after_an_exception(bus):
    with pytest.raises(RuntimeError, match="boom"):
        with DynamixelPlant(bus.port, realtime=False) as plant:
            plant.reset()
            raise RuntimeError("boom")
    held = [sid for (_, inst, sid, addr, _) in bus.log if inst == "write" and addr == 30]
    assert sorted(held) == list(range(1, 9))
    plant.close()  # idempotent


def test_servo_error_bits_hold_that_servo_and_raise_one_bus_error(bus):
    plant = DynamixelPlant(bus.port, realtime=False)
    plant.reset()
    plant.step()
    before = bus.servos[5].goal()
    bus.servos[5].error = 0x20  # overload
    q = np.zeros(8)
    q[4] = 1.0
    plant.apply(Command(q_des=q))
    with pytest.raises(
        BusError, match=r"servo 5 \(joint 5\) reports overload; safe state 'hold' confirmed"
    ) as err:
        plant.step()
    assert err.value.safe == [5]
    assert abs(bus.servos[5].goal() - before) <= 1  # its goal is its present position, not the new one
    with pytest.raises(RuntimeError, match="before reset"):  # after a bus error the plant needs a reset
        plant.step()
    plant.close()


def test_emulated_faults_follow_the_design(bus):
    plant = DynamixelPlant(bus.port, dt=0.01, realtime=True)
    plant.reset()
    plant.inject(FaultSet.parse("frozen:2+offset:4@30+imprecise:6@10"))
    frozen_goal = bus.servos[2].goal()
    q = np.zeros(8)
    q[1], q[3], q[5] = 0.4, 0.2, 0.3
    m = settle(plant, q, steps=50)
    assert bus.servos[2].goal() == frozen_goal  # frozen: ignores the command
    assert bus.servos[4].goal() == AX12A.rad_to_ticks(0.2 + math.radians(30))  # offset: goal shifted by δ
    assert abs(m.q[3] - 0.2) < 0.01  # ... while the reading is the unshifted angle
    errors = set()
    for k in range(30):  # a new goal 1° on each period: a new draw each
        q[5] = 0.3 + math.radians(1.0) * (k % 2)
        plant.apply(Command(q_des=q))
        plant.step()
        errors.add(round(AX12A.ticks_to_rad(bus.servos[6].goal()) - q[5], 4))
    assert len(errors) > 2 and max(abs(e) for e in errors) <= math.radians(10) + 0.006
    plant.close()


def test_bad_configuration(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_config(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text('[[servo]]\njoint = 1\nid = 1\nmodel = "XM-430"\n')
    with pytest.raises(ValueError, match="unknown servo model 'XM-430'"):
        load_config(tmp_path / "bad.toml")
    with pytest.raises(ValueError, match="cannot open serial port"):
        DynamixelPlant("/dev/does-not-exist")


def test_mixed_bus_with_protocol_2_shoulder(tmp_path):
    bus = paper_arm_bus(p2_joints=(1, 2, 3))
    try:
        text = (
            load_config.__globals__["resources"]
            .files("bpm_control.hardware")
            .joinpath("default_arm.toml")
            .read_text()
        )
        text = text.replace('model = "MX-106"', 'model = "MX-106(2.0)"')
        path = tmp_path / "mixed.toml"
        path.write_text(text)
        plant = DynamixelPlant(bus.port, config=str(path), dt=0.01, realtime=True)
        plant.reset()
        q = np.zeros(8)
        q[1] = 0.5
        m = settle(plant, q, steps=40)
        assert bus.servos[2].goal() == MX106_P2.rad_to_ticks(0.5)  # 4-byte goal at address 116
        assert abs(m.q[1] - 0.5) < 0.01  # read back by protocol 2.0 sync read
        assert any(p == 2.0 and inst == "sync_write" for (p, inst, *_) in bus.log)
        plant.close()
    finally:
        bus.close()


def test_one_fault_schedule_drives_both_plants(bus, arm):
    """The same fault string and command stream give the same hidden angles and draws (same seed)."""
    spec = "offset:4@30+imprecise:6@10+imprecise:2@5:t=0.07"
    hw = DynamixelPlant(bus.port, dt=0.01, realtime=False, seed=11)
    sim = DartPlant(arm, dt=0.01, seed=11, with_object=False)
    hw.reset()
    sim.reset()
    hw.inject(FaultSet.parse(spec))
    sim.inject(FaultSet.parse(spec))
    q = HOME.copy()
    sim_hidden, hw_hidden = [], []
    for k in range(30):
        q[3] = HOME[3] + 0.01 * k
        q[5] = HOME[5] + 0.02 * (k // 5)  # joint 6's goal moves every 5th period: 6 goals
        command = Command(q_des=q, dq_des=np.full(8, 0.5), tau=sim.skeleton.getGravityForces())
        for plant, record in ((sim, sim_hidden), (hw, hw_hidden)):
            plant.apply(command)
            plant.step()
            record.append(plant.hidden_offset)
    sim_hidden, hw_hidden = np.array(sim_hidden), np.array(hw_hidden)
    assert np.allclose(sim_hidden, hw_hidden, atol=1e-12)
    assert np.allclose(sim_hidden[:, 3], math.radians(30))
    assert len(np.unique(sim_hidden[:, 5])) == 6  # one draw per goal
    assert len(np.unique(sim_hidden[7:, 1])) == 1  # joint 2 is held still: it stays where it landed
    assert np.all(sim_hidden[:6, 1] == 0) and np.all(sim_hidden[7:, 1] != 0)  # onset at 0.07 s
    link_minus_encoder = sim.link_positions - sim._measure(0, 0, 0).q
    assert np.allclose(link_minus_encoder, sim_hidden[-1], atol=1e-9)
    hw.close()


# --- bus faults (issue: the safe state must be real, per servo, and reported as it is) ----------
def _ticks(bus) -> dict[int, int]:
    return {sid: int(round(s.position)) for sid, s in bus.servos.items()}


def test_a_read_failure_during_reset_never_drives_to_a_default_pose(bus):
    before = _ticks(bus)
    for _sid, servo in bus.servos.items():  # the arm rests away from the servos' centre ticks
        servo.position = servo.ticks / 2 + 60
    before = _ticks(bus)
    plant = DynamixelPlant(bus.port, realtime=False)
    bus.drop_reads = 10_000  # every read fails: nothing is known of where the arm is
    with pytest.raises(BusError) as err:
        plant.reset()
    time.sleep(0.1)
    assert all(abs(t - before[sid]) <= 1 for sid, t in _ticks(bus).items()), "a servo moved"
    goals = bus.goal_writes()
    assert all(abs(tick - before[sid]) <= 1 for sid, tick in goals)  # a hold only ever where the servo was
    assert "safe state 'hold'" in str(err.value)
    plant.close()


def test_a_partial_torque_enable_is_rolled_back_to_torque_off(bus, tmp_path):
    config = tmp_path / "arm.toml"
    config.write_text(_default_toml().replace('safe_state = "hold"', 'safe_state = "torque_off"'))
    plant = DynamixelPlant(bus.port, realtime=False, config=str(config))
    bus.deaf_to_writes = {5}  # servo 5 answers pings and reads but not writes
    with pytest.raises(BusError) as err:
        plant.reset()
    assert [sid for sid, s in bus.servos.items() if s.torque()] == []  # 1–4 were enabled, then turned off
    assert "torque enable of servo 5 failed" in str(err.value)
    # servo 5 never took the enable: its Torque Enable reads 0, which is what the report confirms
    assert set(err.value.safe) == set(range(1, 9)) and err.value.unsafe == []
    plant.close()


def test_a_servo_that_is_on_and_ignores_the_torque_off_write_is_reported_unconfirmed(bus, tmp_path):
    config = tmp_path / "arm.toml"
    config.write_text(_default_toml().replace('safe_state = "hold"', 'safe_state = "torque_off"'))
    plant = DynamixelPlant(bus.port, realtime=False, config=str(config))
    plant.reset()
    bus.deaf_to_writes = {5}
    bus.drop_reads = 4  # every try of the next period's first read: the bus failure stops the arm
    with pytest.raises(BusError, match=r"not confirmed on joints \[5\]") as err:
        plant.step()
    assert err.value.unsafe == [5] and bus.servos[5].torque() == 1
    assert sorted(sid for sid, s in bus.servos.items() if not s.torque()) == [1, 2, 3, 4, 6, 7, 8]
    plant.close()
    assert plant.last_stop.unconfirmed == [5]


def test_an_unplugged_adapter_is_a_bus_error_and_close_still_tries(bus):
    plant = DynamixelPlant(bus.port, realtime=False)
    plant.reset()
    plant.step()
    bus.unplug()
    with pytest.raises(BusError) as err:
        for _ in range(5):
            plant.step()
    assert "serial adapter" in str(err.value) or "failed after" in str(err.value)
    assert set(err.value.unsafe) == set(range(1, 9))  # nothing acknowledged: said so, not "safe"
    plant.close()  # no exception, and it tried


def test_close_turns_torque_off_after_holding(bus):
    plant = DynamixelPlant(bus.port, realtime=False)
    plant.reset()
    settle(plant, HOME, steps=5)
    plant.close()
    assert all(s.torque() == 0 for s in bus.servos.values())
    assert {sid for sid, value in bus.torque_writes() if value == 0} == set(bus.servos)


def test_scan_refuses_a_model_mismatch_before_any_torque(bus):
    bus.servos[4].table[0:2] = (320).to_bytes(2, "little")  # declared AX-12A, really a 4096-tick MX-106
    plant = DynamixelPlant(bus.port, realtime=False)
    with pytest.raises(
        ValueError, match="servo 4 .joint 4. reports model number 320, the configuration says AX-12A"
    ):
        plant.reset()
    assert bus.torque_writes() == []
    plant.close()
    from bpm_control.hardware import tools

    result = tools.scan(bus.port)
    assert not result["ok"] and [r["id"] for r in result["servos"] if not r["ok"]] == [4]


def test_read_and_calibrate_send_no_torque_write(bus, tmp_path):
    from bpm_control.hardware import tools

    bus.servos[2].position = 2048 + 100  # joint 2 sits 100 ticks past its centre
    result = tools.read(bus.port)
    angle = next(j["angle_deg"] for j in result["joints"] if j["joint"] == 2)
    assert angle == pytest.approx(100 * 360 / 4095, abs=0.1)
    out = tmp_path / "calibrated.toml"
    cal = tools.calibrate(bus.port, out)
    assert cal["zero_offset_deg"][2] == pytest.approx(100 * 360 / 4095, abs=0.1)
    assert load_config(out).servos[1].zero_offset == pytest.approx(math.radians(100 * 360 / 4095), abs=1e-3)
    assert not [entry for entry in bus.log if entry[1] in ("write", "sync_write")]  # read-only throughout


def _default_toml() -> str:
    from importlib import resources

    return (resources.files("bpm_control.hardware") / "default_arm.toml").read_text()


def test_realtime_periods_are_measured_and_overruns_counted(bus, monkeypatch):
    """A controller that assumes dt must know when a period took longer: the plant keeps count
    (on a clock of its own here, so that the machine's load cannot move the numbers)."""
    import bpm_control.hardware.dynamixel_plant as driver

    class Clock:
        now = 1000.0

        def monotonic(self) -> float:
            return self.now

        def sleep(self, seconds: float) -> None:
            self.now += max(seconds, 0.0)

    clock = Clock()
    monkeypatch.setattr(driver, "time", clock)
    plant = DynamixelPlant(bus.port, dt=0.01, realtime=True)
    plant.reset()
    for k in range(20):
        clock.now += 0.004  # the controller's share of a period
        if k == 10:
            clock.now += 0.02  # a slow step: this period runs 2.4 dt
        plant.step()
    summary = plant.period_summary
    plant.close()
    assert summary["periods"] == 19  # the first step after the reset starts the clock
    assert summary["overruns"] == 1
    assert summary["max_s"] == pytest.approx(0.024)
    assert summary["mean_s"] == pytest.approx((18 * 0.01 + 0.024) / 19)


def _step_response(servo, goal_ticks: int, seconds: float, dt: float = 0.002) -> np.ndarray:
    """Positions of an emulated servo after a goal step, on a clock of the test's own."""
    import time as clock

    servo._write_int(servo.goal_address, goal_ticks)
    servo.table[servo.torque_address] = 1
    positions = []
    for _ in range(int(round(seconds / dt))):
        servo.last_update = clock.monotonic() - dt
        servo.advance()
        positions.append(servo.position)
    return np.array(positions)


def test_an_emulated_servo_on_a_link_inertia_accelerates_overshoots_nothing_past_its_speed_and_settles():
    """The loop k·e − b·q̇ = J·q̈ (the inertia option): the motion starts from rest (a lag jumps at
    once), stays within the no-load speed, and ends at the goal. k/J = 2e3 1/s² is joint 3's at HOME;
    the wrist's 4e4 needs the implicit step to stay stable at 2 ms."""
    from dynamixel_emulator import EmulatedServo

    from bpm_control.models.servo_models import PHYSICS

    ax = PHYSICS["AX-12A"]
    lagged, inertial = (
        EmulatedServo(
            5, 1.0, 1024, 30, 36, 24, 2, 12, max_speed=ax.no_load_speed / ax.rad_per_tick, time_constant=0.027
        )
        for _ in range(2)
    )
    inertial.stiffness_over_inertia = 2e3
    start, goal = lagged.position, lagged.position + 100  # ≈ 29° on an AX-12A
    lag_path, inertia_path = _step_response(lagged, int(goal), 1.0), _step_response(inertial, int(goal), 1.0)
    assert inertia_path[0] - start < 0.5 * (lag_path[0] - start)  # it has to accelerate first
    speeds = np.abs(np.diff(np.r_[start, inertia_path])) / 0.002
    assert (
        speeds.max() <= inertial.max_speed * 1.01
    )  # (the step measured on a real clock: a little over 2 ms)
    assert abs(inertia_path[-1] - goal) < 1.0 and abs(lag_path[-1] - goal) < 1.0
    wrist = EmulatedServo(
        6,
        1.0,
        1024,
        30,
        36,
        24,
        2,
        12,
        max_speed=ax.no_load_speed / ax.rad_per_tick,
        time_constant=0.027,
        stiffness_over_inertia=4e4,
    )
    wrist_path = _step_response(wrist, int(goal), 1.0)
    assert np.isfinite(wrist_path).all() and abs(wrist_path[-1] - goal) < 1.0
