"""The real arm behind the Plant protocol: Dynamixel servos on one bus, through dynamixel-sdk.

Each period: the goals (and moving speeds) go out in one sync write per protocol, then every
servo's status block (position, load, voltage, temperature) comes back (protocol 2.0: one sync
read; protocol 1.0: one read per servo — sync read is a 2.0 instruction, and dynamixel-sdk 4.1.0's
GroupBulkRead is broken on 1.0). The error byte of every status packet is looked at (on 2.0 with
Hardware Error Status behind its alert flag): a servo reporting an error holds and the step raises
one BusError. Servos close their own position loops, so `Command.q_des` / `dq_des` drive them and
`tau` is ignored.

The driver never assumes the servos' state: at open it reads every servo's Torque Enable and
present position; `close()` turns off every servo whose Torque Enable reads on, whoever turned it
on; `step()` / `apply()` before `reset()` are refused. While the plant is open a stop signal or the
interpreter's exit runs `close()` (hardware/safe_stop.py).

Faults are emulated in the driver (the paper disabled joints on purpose) with the same FaultSchedule
the DART plant uses, on the plant's own clock (periods stepped × dt), so both behave alike.
"""

from __future__ import annotations

import logging
import termios
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import dynamixel_sdk as sdk
import numpy as np
import serial

from bpm_control.hardware import safe_stop
from bpm_control.hardware.config import BusConfig, ServoConfig, load_config
from bpm_control.hardware.servos import (
    HARDWARE_ALERT,
    decode_error,
    decode_hardware_error,
    decode_status,
)
from bpm_control.models.arm import Arm
from bpm_control.models.fault_schedule import DEFAULT_DEADBAND, FaultSchedule
from bpm_control.models.faults import FaultSet
from bpm_control.models.plant import NQ, Actuation, Command, Measurement

logger = logging.getLogger(__name__)

GRIPPER_JOINT = NQ  # joint 8: its servo angle maps to jaw opening (m), not to a joint angle
RESET_SPEED = 1.0  # rad/s: moving speed toward the reset goal
RESET_TOLERANCE = 0.1  # rad: the arm has settled near its start pose (position servos droop under load)
RESET_STILL = 0.002  # rad per period: settled
RESET_TIMEOUT = 10.0  # s
MIN_SPEED = 0.05  # rad/s: a moving speed of 0 means "as fast as possible" on a Dynamixel
DEFAULT_DT = 0.01  # s: 100 Hz, five periods per 50 ms policy period; eight protocol-1.0 status reads at
#                    1 Mbps with a 1 ms latency timer take most of it (`period_summary` counts overruns)
STALE_REPLY_WAIT = 0.01  # s: a signal can land between a request and its reply; let the reply arrive


class BusError(RuntimeError):
    """The bus failed after the configured retries, or a servo reported an error. `safe` /
    `unsafe`: the joints whose safe state was confirmed by read-back, and those whose was not."""

    def __init__(self, message: str, safe: list[int] | None = None, unsafe: list[int] | None = None) -> None:
        super().__init__(message)
        self.safe, self.unsafe = list(safe or []), list(unsafe or [])


class NotResetError(RuntimeError):
    """step() or apply() before a successful reset(): nothing is written."""


@dataclass
class StopReport:
    """What the last safe stop confirmed by read-back, by joint."""

    held: list[int] = field(default_factory=list)
    torque_off: list[int] = field(default_factory=list)
    unconfirmed: list[int] = field(default_factory=list)


BUS_EXCEPTIONS = (OSError, termios.error, serial.SerialException)  # an unplugged adapter raises these
OVERRUN = 1.5  # a realtime period longer than this many dt is an overrun
LATENCY_TIMER_MS = 1  # the USB adapter's latency timer we ask for (Linux default 16 ms)


def open_port(port: str, baudrate: int) -> tuple[sdk.PortHandler, int | None]:
    """The serial port opened at `baudrate`, and the adapter's latency timer (set where allowed);
    one ValueError naming the port if it cannot be opened."""
    handler = sdk.PortHandler(port)
    try:
        opened = handler.openPort()
    except BUS_EXCEPTIONS as exc:
        raise ValueError(f"cannot open serial port {port!r}: {exc}") from exc
    if not opened:
        raise ValueError(f"cannot open serial port {port!r}")
    if not handler.setBaudRate(baudrate):
        handler.closePort()
        raise ValueError(f"cannot set baud rate {baudrate} on {port!r}")
    return handler, set_latency_timer(port, LATENCY_TIMER_MS)


class DynamixelPlant:
    """Plant over a Dynamixel bus. `dt` is the period `step()` keeps (when `realtime`)."""

    actuation = Actuation.SERVO  # position servos: the reach env drives them through leading set-points

    def __init__(
        self,
        port: str,
        baudrate: int | None = None,
        config: BusConfig | str | None = None,
        arm: Arm | None = None,
        dt: float = DEFAULT_DT,
        seed: int = 0,
        realtime: bool = True,
        deadband: float = DEFAULT_DEADBAND,
        pose_source: Callable[[], tuple] | None = None,
    ) -> None:
        self.config = config if isinstance(config, BusConfig) else load_config(config)
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.arm = arm if arm is not None else Arm.default()
        self.dt, self.realtime = float(dt), realtime
        self.pose_source = pose_source
        self._rng = np.random.default_rng(seed)
        self.port, self.latency_timer_ms = open_port(port, baudrate or self.config.baudrate)
        self.handlers = {p: sdk.PacketHandler(p) for p in self.config.protocols}
        self._servos = self.config.servos
        self._torque: dict[int, bool | None] = {s.id: None for s in self._servos}  # None: not known
        self._present_valid = np.zeros(NQ, dtype=bool)  # a position was read from this servo
        self._checked = False
        self._ready = False  # a reset() succeeded since the last bus failure
        self._closed = False
        self.stopping = False  # close() is under way (a stop signal then waits for it)
        self.last_stop = StopReport()
        self.health: dict[int, dict[str, float]] = {}  # joint -> load, voltage, temperature
        self._t0 = time.monotonic()
        self._last_step: float | None = None
        # realtime periods kept since construction: count, summed and longest (s), overruns (> 1.5 dt)
        self._kept_count, self._kept_total, self._kept_longest, self._overruns = 0, 0.0, 0.0, 0
        self._goal = np.zeros(NQ)
        self._speed = np.zeros(NQ)
        self._present = np.zeros(NQ)
        self._commanded = np.zeros(NQ)  # the last commanded goal (encoder frame)
        self._periods = 0
        self._q_prev: tuple[np.ndarray, float] | None = None
        self.servo_errors: dict[int, list[str]] = {}
        self._schedule = FaultSchedule(self.arm.lower, self.arm.upper, self._rng, deadband)
        self.torque_at_open = self._read_state()  # before anything is written
        safe_stop.register(self)

    # --- Plant protocol ----------------------------------------------------------------------
    def reset(self, q0: np.ndarray | None = None) -> Measurement:
        """Ping and check every servo's model (once), read where the arm is, hold there, then turn
        torque on servo by servo (a failure rolls the enabled ones back to the safe state)."""
        self._check_open()
        self._ready = False
        self._schedule.clear()
        self._periods = 0
        if not self._checked:
            mismatch = [
                r
                for r in scan_bus(self.port, self.handlers, self._servos, self.config.retries)
                if not r["ok"]
            ]
            if mismatch:
                raise ValueError(
                    "servo check failed before any torque: " + "; ".join(r["problem"] for r in mismatch)
                )
            self._checked = True
            logger.info("bus %s: every servo answers with its configured model", self.port.getPortName())
        q = self._read_positions()
        self._goal = q.copy()
        self._speed = np.full(NQ, RESET_SPEED)
        self._send_goals()  # torque goes on where the arm already is
        for servo in self._servos:
            handler = self.handlers[servo.model.protocol]
            self._torque[servo.id] = None  # from the first write on, unknown until acknowledged
            self._retry(
                lambda servo=servo, handler=handler: handler.write1ByteTxRx(
                    self.port, servo.id, servo.model.torque_enable, 1
                )[0],
                f"torque enable of servo {servo.id}",
                handler,
            )
            self._torque[servo.id] = True
        self._goal = q.copy() if q0 is None else self._safe_goal(self.arm.check_q(q0, "q0"))
        self._commanded = self._goal.copy()
        self._speed = np.full(NQ, RESET_SPEED)
        self._send_goals()
        if q0 is not None:  # an episode starts with the arm at rest at q0, not on its way there
            q = self._wait_until_at(self._goal)
        self._q_prev = None
        self._last_step = None  # the first period after a reset starts now
        self._t0 = time.monotonic()
        self._ready = True
        logger.info("torque on, the arm held at %s", np.round(q, 3).tolist())
        return self._measure(q)

    def _wait_until_at(self, goal: np.ndarray) -> np.ndarray:
        """Read until every joint has settled within RESET_TOLERANCE of `goal` (RESET_TIMEOUT at most)."""
        deadline = time.monotonic() + RESET_TIMEOUT
        q = self._read_positions()
        while time.monotonic() < deadline:
            time.sleep(self.dt)
            previous, q = q, self._read_positions()
            if (
                np.abs(q[: GRIPPER_JOINT - 1] - goal[: GRIPPER_JOINT - 1]).max() <= RESET_TOLERANCE
                and np.abs(q - previous).max() <= RESET_STILL
            ):
                return q
        far = int(np.argmax(np.abs(q[: GRIPPER_JOINT - 1] - goal[: GRIPPER_JOINT - 1]))) + 1
        raise ValueError(
            f"reset: joint {far} is still {abs(q[far - 1] - goal[far - 1]):.3f} rad from its start "
            f"angle after {RESET_TIMEOUT:.0f} s (blocked, or a servo without torque?)"
        )

    def apply(self, command: Command) -> None:
        if not isinstance(command, Command):
            raise ValueError(f"apply() takes a Command, got {type(command).__name__}")
        self._check_ready("apply")
        self._commanded = command.landing_goal.copy()
        self._update_faults()
        schedule = self._schedule
        goal = command.q_des + schedule.hidden  # offset / imprecise: the link sits δ from the reading
        goal[schedule.frozen] = schedule.frozen_at[schedule.frozen]
        self._goal = self._safe_goal(goal)
        self._speed = np.maximum(np.abs(command.dq_des), MIN_SPEED)

    def step(self) -> Measurement:
        self._check_ready("step")
        if self.realtime and self._last_step is not None:
            wait = self._last_step + self.dt - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        now = time.monotonic()
        if self.realtime and self._last_step is not None:
            kept = now - self._last_step
            self._kept_count += 1
            self._kept_total += kept
            self._kept_longest = max(self._kept_longest, kept)
            self._overruns += kept > OVERRUN * self.dt
        self._last_step = now
        self._send_goals()
        self._periods += 1
        q = self._read_positions()
        return self._measure(q)

    @property
    def period_summary(self) -> dict:
        """The realtime periods kept since construction: count, mean and longest (s), overruns."""
        count = self._kept_count
        return {
            "periods": count,
            "mean_s": self._kept_total / count if count else float("nan"),
            "max_s": self._kept_longest,
            "overruns": self._overruns,
            "dt_s": self.dt,
        }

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
        """Hold every servo whose torque reads on where it was last read, then turn its torque off,
        each confirmed by read-back, and release the port (idempotent; after a bus failure it still
        tries every servo not confirmed off). `last_stop` says what was confirmed."""
        if self._closed or self.stopping:
            return
        self.stopping = True
        try:
            self.port.is_using = False  # a request interrupted by a signal left the SDK's port busy
            time.sleep(STALE_REPLY_WAIT)
            held, _ = self._safe_stop("hold")
            off, on = self._safe_stop("torque_off")
            self.last_stop = StopReport(held=held, torque_off=off, unconfirmed=on)
            logger.info(self.stop_summary())
        finally:
            self._closed, self._ready = True, False
            safe_stop.release(self)
            try:
                self.port.closePort()
            except BUS_EXCEPTIONS:
                pass
            self.stopping = False

    def stop_summary(self) -> str:
        """One line: which joints the last safe stop held and turned off, confirmed by read-back."""
        r = self.last_stop
        return (
            f"safe stop: held joints {r.held or 'none'}, "
            f"torque off confirmed on joints {r.torque_off or 'none'}, "
            f"not confirmed on joints {r.unconfirmed or 'none'}"
        )

    def __enter__(self) -> DynamixelPlant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise NotResetError("the Dynamixel plant is closed; open a new one")

    def _check_ready(self, what: str) -> None:
        self._check_open()
        if not self._ready:
            raise NotResetError(
                f"DynamixelPlant.{what}() before reset() (or after a bus error): call reset() "
                "first; nothing was written"
            )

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
            self._retry(writer.txPacket, "sync write of goal positions", handler)

    def _read_positions(self) -> np.ndarray:
        """Every servo's status block: joint angles (encoder frame), health, and the error byte of
        each status packet. A servo reporting an error holds where it is and one BusError says so."""
        q = np.zeros(NQ)
        errors: dict[int, list[str]] = {}
        for protocol, handler in self.handlers.items():
            group = [s for s in self._servos if s.model.protocol == protocol]
            if protocol == 2.0:
                replies = self._retry_sync_read(group, handler)
            else:  # protocol 1.0: one read per servo
                replies = [
                    self._retry_read(
                        lambda s=s, handler=handler: handler.readTxRx(
                            self.port, s.id, s.model.status_address, s.model.status_size
                        ),
                        s,
                        handler,
                    )
                    for s in group
                ]
            for s, (block, error) in zip(group, replies):
                if error:
                    errors[s.joint] = decode_error(protocol, error) + self._hardware_errors(s, handler, error)
                status = decode_status(bytes(block), protocol)
                self.health[s.joint] = {k: v for k, v in status.items() if k != "position"}
                q[s.joint - 1] = self._joint_angle(s, s.model.ticks_to_rad(int(status["position"])))
                self._present[s.joint - 1] = q[s.joint - 1]  # the last *read* position, servo by servo
                self._present_valid[s.joint - 1] = True
        self.servo_errors = errors
        if errors:
            self._servo_error(errors)
        return q

    def _hardware_errors(self, s: ServoConfig, handler, error: int) -> list[str]:
        """Protocol 2.0: the alert flag says why only in Hardware Error Status (read it)."""
        if s.model.hardware_error_address is None or not error & HARDWARE_ALERT:
            return []
        status = self._read_register(s, s.model.hardware_error_address, 1)
        return ["hardware_error_status_unreadable"] if status is None else decode_hardware_error(status)

    def _servo_error(self, errors: dict[int, list[str]]) -> None:
        """The servos reporting errors hold (confirmed by read-back); one BusError names them."""
        held, not_held = [], []
        for s in self._servos:
            if s.joint in errors:
                (held if self._stop_servo(s, "hold") else not_held).append(s.joint)
        self._ready = False
        named = "; ".join(
            f"servo {s.id} (joint {s.joint}) reports {', '.join(errors[s.joint]) or 'an error'}"
            for s in self._servos
            if s.joint in errors
        )
        raise BusError(
            f"{named}; safe state 'hold' confirmed by read-back on joints {held or 'none'}, "
            f"not confirmed on joints {not_held or 'none'}",
            held,
            not_held,
        )

    def _retry_sync_read(self, group: list[ServoConfig], handler) -> list[tuple[list[int], int]]:
        """Protocol 2.0 sync read of the group's status blocks, each reply's error byte kept
        (dynamixel-sdk's GroupSyncRead drops it): [(block, error)] in group order."""
        m = group[0].model
        ids = [s.id for s in group]
        reason = ""
        for _ in range(self.config.retries + 1):
            try:
                result = handler.syncReadTx(self.port, m.status_address, m.status_size, ids, len(ids), False)
                replies = []
                for s in group:
                    if result != sdk.COMM_SUCCESS:
                        break
                    block, result, error = handler.readRx(self.port, s.id, m.status_size)
                    replies.append((block, error))
            except BUS_EXCEPTIONS as exc:
                self._fail(
                    "sync read of the status blocks failed: the serial adapter raised "
                    f"{type(exc).__name__}: {exc}"
                )
            if result == sdk.COMM_SUCCESS and len(replies) == len(group):
                return replies
            reason = handler.getTxRxResult(result)
        self._fail(f"sync read of the status blocks failed after {self.config.retries} retries: {reason}")
        raise AssertionError("unreachable")

    def _read_state(self) -> dict[int, bool | None]:
        """Torque Enable and present position of every servo, read without writing (None: no answer)."""
        for s in self._servos:
            torque = self._read_register(s, s.model.torque_enable, 1)
            self._torque[s.id] = None if torque is None else bool(torque)
            position = self._read_register(s, s.model.present_position, s.model.present_size)
            if position is not None:
                angle = s.model.ticks_to_rad(_signed(position, s.model.present_size))
                self._present[s.joint - 1] = self._joint_angle(s, angle)
                self._present_valid[s.joint - 1] = True
        return dict(self._torque)

    def _read_register(self, s: ServoConfig, address: int, size: int) -> int | None:
        """One register of one servo (retried), or None when it does not answer."""
        handler = self.handlers[s.model.protocol]
        read = {1: handler.read1ByteTxRx, 2: handler.read2ByteTxRx, 4: handler.read4ByteTxRx}[size]
        for _ in range(self.config.retries + 1):
            try:
                value, result, _ = read(self.port, s.id, address)
            except BUS_EXCEPTIONS:
                return None
            if result == sdk.COMM_SUCCESS:
                return int(value)
        return None

    def _write_register(self, s: ServoConfig, address: int, size: int, value: int) -> bool:
        """One register of one servo (retried); whether a status packet acknowledged it."""
        handler = self.handlers[s.model.protocol]
        write = {1: handler.write1ByteTxRx, 2: handler.write2ByteTxRx, 4: handler.write4ByteTxRx}[size]
        for _ in range(self.config.retries + 1):
            try:
                result = write(self.port, s.id, address, value)[0]
            except BUS_EXCEPTIONS:
                return False
            if result == sdk.COMM_SUCCESS:
                return True
        return False

    def _retry(self, action: Callable[[], int], what: str, handler) -> None:
        reason = ""
        for _ in range(self.config.retries + 1):
            try:
                result = action()
            except BUS_EXCEPTIONS as exc:  # the adapter is gone: no retry helps
                self._fail(f"{what} failed: the serial adapter raised {type(exc).__name__}: {exc}")
            if result == sdk.COMM_SUCCESS:
                return
            reason = handler.getTxRxResult(result)
        self._fail(f"{what} failed after {self.config.retries} retries: {reason}")

    def _retry_read(self, action: Callable[[], tuple], s: ServoConfig, handler) -> tuple:
        reason = ""
        for _ in range(self.config.retries + 1):
            try:
                value, result, error = action()
            except BUS_EXCEPTIONS as exc:
                self._fail(
                    f"reading servo {s.id} (joint {s.joint}) failed: the serial adapter raised "
                    f"{type(exc).__name__}: {exc}"
                )
            if result == sdk.COMM_SUCCESS:
                return value, error
            reason = handler.getTxRxResult(result)
        self._fail(
            f"reading servo {s.id} (joint {s.joint}) failed after {self.config.retries} retries: {reason}"
        )
        raise AssertionError("unreachable")

    def _fail(self, message: str) -> None:
        state = self.config.safe_state
        logger.error("%s: putting every servo in the safe state %r", message, state)
        safe, unsafe = self._safe_stop(state)
        self._ready = False
        raise BusError(
            f"{message}; safe state {state!r} confirmed by read-back on joints {safe or 'none'}, "
            f"not confirmed on joints {unsafe or 'none'}",
            safe,
            unsafe,
        )

    def _safe_stop(self, state: str) -> tuple[list[int], list[int]]:
        """Every servo to `state` ("hold" or "torque_off"), best effort: the joints confirmed by
        read-back, and the others."""
        safe, unsafe = [], []
        for s in self._servos:
            (safe if self._stop_servo(s, state) else unsafe).append(s.joint)
        return safe, unsafe

    def _stop_servo(self, s: ServoConfig, state: str) -> bool:
        """One servo to its safe state, confirmed by read-back. A servo whose Torque Enable reads 0
        is safe as it is (nothing is written to it). "hold": goal = its last *read* position (a servo
        never read is turned off instead, never sent to a default pose); "torque_off": Torque Enable
        0. The write must be acknowledged and the register must read back as written."""
        torque = self._read_register(s, s.model.torque_enable, 1)
        if torque is not None:
            self._torque[s.id] = bool(torque)
        if torque == 0:
            return True
        if state == "hold" and self._present_valid[s.joint - 1]:
            tick = s.model.rad_to_ticks(self._servo_angle(s, self._present[s.joint - 1]))
            address, size = s.model.goal_position, s.model.goal_size
        else:
            tick, address, size = 0, s.model.torque_enable, 1
        confirmed = (
            self._write_register(s, address, size, tick) and self._read_register(s, address, size) == tick
        )
        if confirmed and address == s.model.torque_enable:
            self._torque[s.id] = False
        return confirmed

    def _measure(self, q_servo: np.ndarray) -> Measurement:
        q = q_servo - self._schedule.hidden  # offset / imprecise: the servo reports its own (unshifted) angle
        t = self._now()
        dq = np.zeros(NQ) if self._q_prev is None else (q - self._q_prev[0]) / max(t - self._q_prev[1], 1e-6)
        self._q_prev = (q.copy(), t)
        pose = self.pose_source() if self.pose_source is not None else None
        return Measurement(
            t=t,
            q=q,
            dq=dq,
            ee_pose=pose,
            servo_errors=dict(self.servo_errors),
            servo_health={j: dict(h) for j, h in self.health.items()},
            actuation=self.actuation,
        )


def scan_bus(port, handlers: dict, servos: tuple[ServoConfig, ...], retries: int = 0) -> list[dict]:
    """Ping every configured servo (`retries` more tries for one that does not answer) and compare
    its model number with the configuration (no torque write): one row per servo with `ok` and, if
    not, the `problem`."""
    rows = []
    for s in servos:
        handler = handlers[s.model.protocol]
        for _ in range(retries + 1):
            try:
                number, result, _ = handler.ping(port, s.id)
            except BUS_EXCEPTIONS as exc:
                number, result = None, None
                problem = f"servo {s.id}: the serial adapter raised {type(exc).__name__}: {exc}"
                break
            problem = (
                None
                if result == sdk.COMM_SUCCESS
                else f"servo {s.id} (joint {s.joint}) does not answer a ping"
            )
            if problem is None:
                break
        if problem is None and number != s.model.model_number:
            problem = (
                f"servo {s.id} (joint {s.joint}) reports model number {number}, the configuration says "
                f"{s.model.name} ({s.model.model_number})"
            )
        rows.append(
            {
                "id": s.id,
                "joint": s.joint,
                "model": s.model.name,
                "model_number": number,
                "ok": problem is None,
                "problem": problem,
            }
        )
    return rows


def set_latency_timer(port: str, ms: int) -> int | None:
    """Set the USB serial adapter's latency timer (Linux sysfs) where allowed; the value in force,
    or None where the port has none (not a USB adapter, another OS)."""
    name = Path(str(port)).resolve().name
    path = Path("/sys/bus/usb-serial/devices") / name / "latency_timer"
    if not path.exists():
        return None
    try:
        path.write_text(str(ms))
    except OSError:
        pass  # not permitted: report what is in force
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def _signed(value: int, size: int) -> int:
    return value - (1 << (8 * size)) if size == 4 and value >= 1 << 31 else value


def _le(value: int, size: int) -> list[int]:
    return [(value >> (8 * k)) & 0xFF for k in range(size)]
