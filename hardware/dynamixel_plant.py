"""The real arm behind the Plant protocol: Dynamixel servos on one bus, through dynamixel-sdk.

Each period: the goals (and moving speeds) go out in one sync write per protocol, then the present
positions come back (protocol 2.0: one sync read; protocol 1.0: one read per servo — sync read is a
2.0 instruction, and dynamixel-sdk 4.1.0's GroupBulkRead is broken on 1.0). Servos close their own
position loops, so `Command.q_des` / `dq_des` drive them and `tau` is ignored.
Faults are emulated in the driver (the paper disabled joints on purpose) with the same FaultSchedule
the DART plant uses, on the plant's own clock (periods stepped × dt), so both behave alike.
"""
from __future__ import annotations

import time
from typing import Callable

import dynamixel_sdk as sdk
import numpy as np

from bpm_control.hardware.config import BusConfig, ServoConfig, load_config
from bpm_control.hardware.servos import decode_error
from bpm_control.models.arm import Arm
from bpm_control.models.fault_schedule import DEFAULT_DEADBAND, FaultSchedule
from bpm_control.models.faults import FaultSet
from bpm_control.models.plant import NQ, Command, Measurement


GRIPPER_JOINT = NQ  # joint 8: its servo angle maps to jaw opening (m), not to a joint angle
RESET_SPEED = 1.0  # rad/s: moving speed toward the reset goal
MIN_SPEED = 0.05  # rad/s: a moving speed of 0 means "as fast as possible" on a Dynamixel


class BusError(RuntimeError):
    """The bus failed after the configured retries; the arm was put in its safe state."""


class DynamixelPlant:
    """Plant over a Dynamixel bus. `dt` is the period `step()` keeps (when `realtime`)."""

    def __init__(self, port: str, baudrate: int | None = None, config: BusConfig | str | None = None,
                 arm: Arm | None = None, dt: float = 0.02, seed: int = 0, realtime: bool = True,
                 deadband: float = DEFAULT_DEADBAND, pose_source: Callable[[], tuple] | None = None) -> None:
        self.config = config if isinstance(config, BusConfig) else load_config(config)
        self.arm = arm if arm is not None else Arm.default()
        self.dt, self.realtime = float(dt), realtime
        self.pose_source = pose_source
        self._rng = np.random.default_rng(seed)
        self.port = sdk.PortHandler(port)
        try:
            opened = self.port.openPort()
        except Exception as exc:  # noqa: BLE001 — pyserial raises SerialException subclasses of OSError
            raise ValueError(f"cannot open serial port {port!r}: {exc}") from exc
        if not opened:
            raise ValueError(f"cannot open serial port {port!r}")
        if not self.port.setBaudRate(baudrate or self.config.baudrate):
            self.port.closePort()
            raise ValueError(f"cannot set baud rate {baudrate or self.config.baudrate} on {port!r}")
        self.handlers = {p: sdk.PacketHandler(p) for p in self.config.protocols}
        self._servos = self.config.servos
        self._torque_on = False
        self._closed = False
        self._t0 = time.monotonic()
        self._last_step = None
        self._goal = np.zeros(NQ)
        self._speed = np.zeros(NQ)
        self._present = np.zeros(NQ)
        self._commanded = np.zeros(NQ)  # the last commanded q_des (encoder frame)
        self._periods = 0
        self._q_prev: np.ndarray | None = None
        self.servo_errors: dict[int, list[str]] = {}
        self._schedule = FaultSchedule(self.arm.lower, self.arm.upper, self._rng, deadband)

    # --- Plant protocol ----------------------------------------------------------------------
    def reset(self, q0: np.ndarray | None = None) -> Measurement:
        self._schedule.clear()
        self._periods = 0
        self._write_all(lambda s: (s.model.torque_enable, 1, 1))
        self._torque_on = True
        q = self._read_positions()
        self._goal = q.copy() if q0 is None else self._safe_goal(self.arm.check_q(q0, "q0"))
        self._commanded = self._goal.copy()
        self._speed = np.full(NQ, RESET_SPEED)
        self._q_prev = None
        self._t0 = time.monotonic()
        self._send_goals()
        return self._measure(q)

    def apply(self, command: Command) -> None:
        if not isinstance(command, Command):
            raise ValueError(f"apply() takes a Command, got {type(command).__name__}")
        self._commanded = command.q_des.copy()
        self._update_faults()
        schedule = self._schedule
        goal = command.q_des + schedule.hidden  # offset / imprecise: the link sits δ from the reading
        goal[schedule.frozen] = schedule.frozen_at[schedule.frozen]
        for joint in self.servo_errors:  # a servo reporting an error stops where it is
            goal[joint - 1] = self._present[joint - 1]
        self._goal = self._safe_goal(goal)
        self._speed = np.maximum(np.abs(command.dq_des), MIN_SPEED)

    def step(self) -> Measurement:
        if self.realtime and self._last_step is not None:
            wait = self._last_step + self.dt - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        self._last_step = time.monotonic()
        self._send_goals()
        self._periods += 1
        q = self._read_positions()
        return self._measure(q)

    def inject(self, faults: FaultSet) -> None:
        """Add emulated faults; each takes effect `onset` seconds of plant time from now."""
        self._schedule.inject(faults, self._fault_clock())
        self._update_faults()

    @property
    def faults(self) -> FaultSet:
        return self._schedule.faults

    @property
    def hidden_offset(self) -> np.ndarray:
        """Link angle minus encoder angle per joint (δ or ε of active emulated faults, else 0)."""
        return self._schedule.hidden.copy()

    def close(self) -> None:
        """Leave the servos in the configured safe state and release the port (idempotent)."""
        if self._closed:
            return
        try:
            self._safe_stop()
        finally:
            self._closed = True
            self.port.closePort()

    def __enter__(self) -> "DynamixelPlant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- faults (emulated in the driver) --------------------------------------------------------
    def _now(self) -> float:
        return time.monotonic() - self._t0

    def _fault_clock(self) -> float:
        """Plant time for the fault timeline: periods stepped since reset × dt (wall time when realtime)."""
        return self._periods * self.dt

    def _update_faults(self) -> None:
        self._schedule.advance(self._fault_clock(), self._present, self._commanded)

    # --- bus I/O ---------------------------------------------------------------------------------
    def _safe_goal(self, q: np.ndarray) -> np.ndarray:
        """Joint limits first, then each servo's own range (in servo units, before sending)."""
        return np.clip(q, self.arm.lower, self.arm.upper)

    def _servo_angle(self, s: ServoConfig, q: float) -> float:
        if s.joint == GRIPPER_JOINT:
            return self.config.gripper_closed_rad + s.direction * q * self.config.gripper_rad_per_m
        return s.joint_to_servo(q)

    def _joint_angle(self, s: ServoConfig, angle: float) -> float:
        if s.joint == GRIPPER_JOINT:
            return (angle - self.config.gripper_closed_rad) * s.direction / self.config.gripper_rad_per_m
        return s.servo_to_joint(angle)

    def goal_ticks(self, q: np.ndarray) -> dict[int, int]:
        """Register values the servos would receive for joint angles q (limits applied)."""
        q = self._safe_goal(q)
        return {s.id: s.model.rad_to_ticks(self._servo_angle(s, q[s.joint - 1])) for s in self._servos}

    def _send_goals(self) -> None:
        ticks = self.goal_ticks(self._goal)
        for protocol, handler in self.handlers.items():
            group = [s for s in self._servos if s.model.protocol == protocol]
            m = group[0].model
            if protocol == 1.0:  # goal position (2 B) and moving speed (2 B) are adjacent: one write
                writer = sdk.GroupSyncWrite(self.port, handler, m.goal_position, 4)
                for s in group:
                    speed = s.model.speed_units(self._speed[s.joint - 1] * abs(s.direction))
                    writer.addParam(s.id, _le(ticks[s.id], 2) + _le(speed, 2))
            else:
                writer = sdk.GroupSyncWrite(self.port, handler, m.goal_position, 4)
                for s in group:
                    writer.addParam(s.id, _le(ticks[s.id], 4))
            self._retry(lambda: writer.txPacket(), "sync write of goal positions", handler)

    def _read_positions(self) -> np.ndarray:
        q = np.zeros(NQ)
        errors: dict[int, list[str]] = {}
        for protocol, handler in self.handlers.items():
            group = [s for s in self._servos if s.model.protocol == protocol]
            if protocol == 2.0:  # one sync read for the whole group
                m = group[0].model
                reader = sdk.GroupSyncRead(self.port, handler, m.present_position, m.present_size)
                for s in group:
                    reader.addParam(s.id)
                self._retry(lambda: reader.txRxPacket(), "sync read of present positions", handler)
                for s in group:
                    if not reader.isAvailable(s.id, m.present_position, m.present_size):
                        self._fail(f"sync read returned no position for servo {s.id}")
                    value = reader.getData(s.id, m.present_position, m.present_size)
                    q[s.joint - 1] = self._joint_angle(s, s.model.ticks_to_rad(_signed(value, m.present_size)))
                continue
            for s in group:  # protocol 1.0: one read per servo (its status carries the error bits)
                value, error = self._retry_read(
                    lambda s=s: handler.read2ByteTxRx(self.port, s.id, s.model.present_position), s, handler)
                if error:
                    errors[s.joint] = decode_error(protocol, error)
                q[s.joint - 1] = self._joint_angle(s, s.model.ticks_to_rad(value))
        self.servo_errors = errors
        self._present = q.copy()
        return q

    def _write_all(self, what: Callable[[ServoConfig], tuple[int, int, int]]) -> None:
        for s in self._servos:
            address, value, size = what(s)
            handler = self.handlers[s.model.protocol]
            write = handler.write1ByteTxRx if size == 1 else handler.write2ByteTxRx
            self._retry(lambda: write(self.port, s.id, address, value)[0], f"write to servo {s.id}", handler)

    def _retry(self, action: Callable[[], int], what: str, handler) -> None:
        result = sdk.COMM_SUCCESS
        for _ in range(self.config.retries + 1):
            result = action()
            if result == sdk.COMM_SUCCESS:
                return
        self._fail(f"{what} failed after {self.config.retries} retries: {handler.getTxRxResult(result)}")

    def _retry_read(self, action: Callable[[], tuple], s: ServoConfig, handler) -> tuple[int, int]:
        result = sdk.COMM_SUCCESS
        for _ in range(self.config.retries + 1):
            value, result, error = action()
            if result == sdk.COMM_SUCCESS:
                return value, error
        self._fail(f"reading servo {s.id} (joint {s.joint}) failed after {self.config.retries} retries: "
                   f"{handler.getTxRxResult(result)}")
        raise AssertionError("unreachable")

    def _fail(self, message: str) -> None:
        try:
            self._safe_stop()
        except BusError:
            pass
        raise BusError(f"{message}; servos put in safe state {self.config.safe_state!r}")

    def _safe_stop(self) -> None:
        """hold: goal = last present position; torque_off: torque disabled. Best effort, once each."""
        if not self._torque_on:
            return
        for s in self._servos:
            handler = self.handlers[s.model.protocol]
            if self.config.safe_state == "torque_off":
                handler.write1ByteTxRx(self.port, s.id, s.model.torque_enable, 0)
            else:
                tick = s.model.rad_to_ticks(self._servo_angle(s, self._present[s.joint - 1]))
                write = handler.write2ByteTxRx if s.model.goal_size == 2 else handler.write4ByteTxRx
                write(self.port, s.id, s.model.goal_position, tick)
        if self.config.safe_state == "torque_off":
            self._torque_on = False

    def _measure(self, q_servo: np.ndarray) -> Measurement:
        q = q_servo - self._schedule.hidden  # offset / imprecise: the servo reports its own (unshifted) angle
        t = self._now()
        dq = np.zeros(NQ) if self._q_prev is None else (q - self._q_prev[0]) / max(t - self._q_prev[1], 1e-6)
        self._q_prev = (q.copy(), t)
        pose = self.pose_source() if self.pose_source is not None else None
        return Measurement(t=t, q=q, dq=dq, ee_pose=pose, servo_errors=dict(self.servo_errors))


def _signed(value: int, size: int) -> int:
    return value - (1 << (8 * size)) if size == 4 and value >= 1 << 31 else value


def _le(value: int, size: int) -> list[int]:
    return [(value >> (8 * k)) & 0xFF for k in range(size)]
