"""An emulated Dynamixel bus on a pseudo-terminal: Protocol 1.0 and 2.0 instruction and status
packets byte for byte, servos with a first-order motion model, and injectable bus faults."""

from __future__ import annotations

import math
import os
import select
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field

P1_HEADER = bytes([0xFF, 0xFF])
P2_HEADER = bytes([0xFF, 0xFF, 0xFD, 0x00])


def p1_checksum(body: bytes) -> int:
    return (~sum(body)) & 0xFF


def crc16(data: bytes) -> int:
    """CRC-16 of the ROBOTIS protocol 2.0 (polynomial 0x8005, initial value 0, no reflection)."""
    crc = 0
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def stuff(payload: bytes) -> bytes:
    """Protocol 2.0 byte stuffing: FF FF FD -> FF FF FD FD."""
    out, i = bytearray(), 0
    while i < len(payload):
        out.append(payload[i])
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd":
            out.append(0xFD)
        i += 1
    return bytes(out)


def p1_packet(servo_id: int, inst_or_error: int, params: bytes = b"") -> bytes:
    body = bytes([servo_id, len(params) + 2, inst_or_error]) + params
    return P1_HEADER + body + bytes([p1_checksum(body)])


def p2_packet(servo_id: int, inst: int, params: bytes = b"") -> bytes:
    payload = stuff(bytes([inst]) + params)
    length = len(payload) + 2
    head = P2_HEADER + bytes([servo_id, length & 0xFF, length >> 8]) + payload
    crc = crc16(head)
    return head + bytes([crc & 0xFF, crc >> 8])


@dataclass
class EmulatedServo:
    id: int
    protocol: float
    ticks: int  # 1024 (AX-12A) or 4096 (MX-106)
    goal_address: int
    present_address: int
    torque_address: int
    size: int  # position register size in bytes
    model_number: int = 0
    max_speed: float = math.inf  # ticks/s: the motor's no-load speed
    speed_unit: float = 0.0  # ticks/s per moving-speed register unit (protocol 1.0, address 32; 0 = max)
    time_constant: float = 0.02
    droop: float = 0.0  # ticks the servo settles short of its goal (its loop against the load)
    # k/J of the loop on the link it drives (1/s²; 0: the link's inertia is neglected and the servo is
    # the first-order lag above); with it the loop is k·(goal − q) − b·q̇ − load = J·q̈, b/k = time_constant
    stiffness_over_inertia: float = 0.0
    velocity: float = 0.0  # ticks/s (with stiffness_over_inertia)
    table: bytearray = field(default_factory=lambda: bytearray(256))
    position: float = 0.0
    error: int = 0
    last_update: float = field(default_factory=time.monotonic)

    def __post_init__(self) -> None:
        self.table[0:2] = int(self.model_number).to_bytes(2, "little")
        self.position = self.ticks / 2
        self._write_int(self.goal_address, int(self.position))
        self._write_int(self.present_address, int(self.position))
        # health registers: input voltage 12.0 V and 36 °C (1.0: 42 / 43; 2.0: 144 (2 B) / 146)
        voltage, temperature = (42, 43) if self.protocol == 1.0 else (144, 146)
        self.table[voltage] = 120
        self.table[temperature] = 36

    def hardware_alert(self, status: int) -> None:
        """Protocol 2.0: set Hardware Error Status (address 70) and the alert flag of every status packet."""
        assert self.protocol == 2.0, "Hardware Error Status is a protocol-2.0 register"
        self.table[70] = status
        self.error |= 0x80

    def _write_int(self, address: int, value: int) -> None:
        self.table[address : address + self.size] = int(value).to_bytes(self.size, "little")

    def goal(self) -> int:
        return int.from_bytes(self.table[self.goal_address : self.goal_address + self.size], "little")

    def torque(self) -> int:
        return self.table[self.torque_address]

    def advance(self) -> None:
        now = time.monotonic()
        dt, self.last_update = now - self.last_update, now
        if not self.torque():
            self.velocity = 0.0
        elif self.stiffness_over_inertia > 0:  # the loop on the link's inertia, implicit Euler (stiff wrists)
            w2, error = self.stiffness_over_inertia, self.goal() - self.droop - self.position
            damping = w2 * self.time_constant
            self.velocity = (self.velocity + dt * w2 * error) / (1 + dt * damping + dt * dt * w2)
            speed = self._speed_limit()
            self.velocity = max(-speed, min(speed, self.velocity))
            self.position += self.velocity * dt
        else:  # a first-order lag toward the goal, at most the moving speed (0: the motor's)
            step = (self.goal() - self.droop - self.position) * (1 - math.exp(-dt / self.time_constant))
            speed = self._speed_limit()
            self.position += max(-speed * dt, min(speed * dt, step))
        self._write_int(self.present_address, int(round(self.position)))

    def _speed_limit(self) -> float:
        register = self.table[32] | self.table[33] << 8 if self.protocol == 1.0 else 0
        return (
            min(self.max_speed, register * self.speed_unit)
            if register and self.speed_unit
            else self.max_speed
        )


class EmulatedBus:
    """Servos behind a pty; `port` is the device path for dynamixel-sdk's PortHandler."""

    def __init__(self, servos: list[EmulatedServo], load: Callable[[dict], None] | None = None) -> None:
        self.servos = {s.id: s for s in servos}
        self.load = load  # sets each servo's droop from the arm's state (None: servos without load)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        tty.setraw(self.master)
        self.port = os.ttyname(self.slave)
        self.drop = 0  # instruction packets to ignore (the SDK then times out)
        self.drop_reads = 0  # READ instructions to ignore (protocol 1.0)
        self.deaf_to_writes: set[int] = set()  # servo IDs that ignore WRITE instructions
        self.deaf_to_sync: set[int] = set()  # servo IDs that ignore their part of a SYNC WRITE
        self.corrupt = 0  # status packets to send with a broken checksum / CRC
        self.log: list[tuple] = []  # (protocol, instruction, servo id, address, value bytes)
        self.packets_seen = 0
        self._buffer = bytearray()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self.master, self.slave):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass

    def goal_writes(self) -> list[tuple[int, int]]:
        """(servo id, goal tick) of every single-servo goal write (the plant's hold)."""
        out = []
        for _, inst, sid, addr, value in self.log:
            if inst == "write" and addr == self.servos[sid].goal_address:
                out.append((sid, int.from_bytes(value, "little")))
        return out

    def unplug(self) -> None:
        """The adapter is pulled: the pty goes away under the SDK."""
        self._stop.set()
        self._thread.join(timeout=2)
        os.close(self.master)
        self.master = -1

    def torque_writes(self) -> list[tuple[int, int]]:
        return [
            (sid, value[0])
            for (_, inst, sid, addr, value) in self.log
            if inst == "write" and addr == self.servos[sid].torque_address
        ]

    # --- serving -------------------------------------------------------------------------------
    def _serve(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.01)
            if self.load is not None:
                self.load(self.servos)
            for s in self.servos.values():
                s.advance()
            if ready:
                try:
                    self._buffer += os.read(self.master, 4096)
                except OSError:
                    return
                self._parse()

    def _send(self, data: bytes) -> None:
        if self.corrupt:
            self.corrupt -= 1
            data = data[:-1] + bytes([(data[-1] + 1) & 0xFF])
        os.write(self.master, data)

    def _parse(self) -> None:
        while True:
            buf = self._buffer
            i = buf.find(P1_HEADER)
            if i < 0:
                self._buffer = bytearray()
                return
            del buf[:i]
            if buf[:4] == P2_HEADER:
                if len(buf) < 7:
                    return
                length = buf[5] | (buf[6] << 8)
                if len(buf) < 7 + length:
                    return
                packet = bytes(buf[: 7 + length])
                del buf[: 7 + length]
                self._handle_p2(packet)
            else:
                if len(buf) < 4:
                    return
                length = buf[3]
                if len(buf) < 4 + length:
                    return
                packet = bytes(buf[: 4 + length])
                del buf[: 4 + length]
                self._handle_p1(packet)

    def _handle_p1(self, packet: bytes) -> None:
        sid, inst, params = packet[2], packet[4], packet[5:-1]
        if p1_checksum(packet[2:-1]) != packet[-1]:
            return
        self.packets_seen += 1
        if self.drop:
            self.drop -= 1
            return
        if inst == 0x83:  # SYNC WRITE: start address, data length, then (id, data) blocks
            address, n = params[0], params[1]
            for k in range(2, len(params), n + 1):
                target = self.servos.get(params[k])
                if target is not None and target.id not in self.deaf_to_sync:
                    data = params[k + 1 : k + 1 + n]
                    target.table[address : address + n] = data
                    self.log.append((1.0, "sync_write", target.id, address, bytes(data)))
            return
        servo = self.servos.get(sid)
        if servo is None:
            return
        if inst == 0x02 and self.drop_reads and params[0] != 0:  # not the model number a ping reads
            self.drop_reads -= 1
            return
        if inst == 0x03 and sid in self.deaf_to_writes:
            return
        if inst == 0x01:  # PING
            self._send(p1_packet(sid, servo.error))
        elif inst == 0x02:  # READ: address, length
            address, n = params[0], params[1]
            self._send(p1_packet(sid, servo.error, bytes(servo.table[address : address + n])))
        elif inst == 0x03:  # WRITE: address, data
            address, data = params[0], params[1:]
            servo.table[address : address + len(data)] = data
            self.log.append((1.0, "write", sid, address, bytes(data)))
            self._send(p1_packet(sid, servo.error))

    def _handle_p2(self, packet: bytes) -> None:
        if crc16(packet[:-2]) != (packet[-2] | (packet[-1] << 8)):
            return
        sid, inst = packet[4], packet[7]
        params = packet[8:-2].replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")
        self.packets_seen += 1
        if self.drop:
            self.drop -= 1
            return
        if inst == 0x83:  # SYNC WRITE: address (2), length (2), then (id, data) blocks
            address, n = params[0] | params[1] << 8, params[2] | params[3] << 8
            for k in range(4, len(params), n + 1):
                target = self.servos.get(params[k])
                if target is not None:
                    target.table[address : address + n] = params[k + 1 : k + 1 + n]
                    self.log.append((2.0, "sync_write", target.id, address, bytes(params[k + 1 : k + 1 + n])))
            return
        if inst == 0x82:  # SYNC READ: address, length, ids — each answers in turn
            address, n = params[0] | params[1] << 8, params[2] | params[3] << 8
            for target_id in params[4:]:
                servo = self.servos.get(target_id)
                if servo is not None:
                    self._send(
                        p2_packet(
                            target_id, 0x55, bytes([servo.error]) + bytes(servo.table[address : address + n])
                        )
                    )
            return
        servo = self.servos.get(sid)
        if servo is None:
            return
        if inst == 0x01:
            self._send(p2_packet(sid, 0x55, bytes([servo.error, servo.table[0], servo.table[1], 0x2C])))
        elif inst == 0x02:
            address, n = params[0] | params[1] << 8, params[2] | params[3] << 8
            self._send(p2_packet(sid, 0x55, bytes([servo.error]) + bytes(servo.table[address : address + n])))
        elif inst == 0x03:
            address, data = params[0] | params[1] << 8, params[2:]
            servo.table[address : address + len(data)] = data
            self.log.append((2.0, "write", sid, address, bytes(data)))
            self._send(p2_packet(sid, 0x55, bytes([servo.error])))


def gravity_load(servos: dict, inertia: bool = False) -> None:
    """The arm's weight on its servos: each of joints 1–7 settles g_i(q)/k_i short of its goal (the
    stiffness k of its model's loop, as in DART's servo plant), with q read from the servos at the
    default calibration (centre tick = joint zero, direction +1). With `inertia` each loop also
    drives the inertia M_ii(q) its joint sees (the mass matrix's diagonal: the joints' coupling is
    left out of this test double)."""
    import numpy as np

    from bpm_control.models import Arm
    from bpm_control.models.servo_models import ARM_SERVOS, PHYSICS, servo_loop_constants

    if not hasattr(gravity_load, "arm"):
        gravity_load.arm = Arm.default()
        gravity_load.k = servo_loop_constants(ARM_SERVOS)[0]
    q = np.zeros(8)
    for joint in range(1, 8):
        s, model = servos[joint], PHYSICS[ARM_SERVOS[joint - 1]]
        q[joint - 1] = (s.position - model.center_tick) * model.rad_per_tick
    g = gravity_load.arm.gravity(q)
    inertias = np.diag(gravity_load.arm.mass_matrix(q)) if inertia else None
    for joint in range(1, 8):
        servos[joint].droop = (
            g[joint - 1] / gravity_load.k[joint - 1] / PHYSICS[ARM_SERVOS[joint - 1]].rad_per_tick
        )
        if inertias is not None:
            servos[joint].stiffness_over_inertia = float(gravity_load.k[joint - 1] / inertias[joint - 1])


def paper_arm_bus(p2_joints: tuple[int, ...] = (), load: bool = False, inertia: bool = False) -> EmulatedBus:
    """IDs 1–8: 1–3 MX-106, 4–8 AX-12A, all protocol 1.0 unless listed in `p2_joints` (MX-106(2.0));
    `load`: the servos carry the arm's weight (they droop under gravity like DART's servo plant);
    `inertia` (with `load`): each loop drives its link's inertia (see `gravity_load`).

    Each arm servo's lag is its loop's own time constant b/k (back-EMF damping over loop stiffness,
    from the servo models DART's servo plant uses): a P-loop on a motor whose inertia is neglected,
    k·(goal − q) − b·q̇ = load, is exactly a first-order lag toward goal − load/k. The gripper keeps
    a 20 ms lag."""
    from bpm_control.models.servo_models import ARM_SERVOS, PHYSICS, servo_loop_constants

    stiffness, back_emf = servo_loop_constants(ARM_SERVOS)
    lag = {joint: float(back_emf[joint - 1] / stiffness[joint - 1]) for joint in range(1, 8)}

    def speeds(name: str, sid: int) -> dict:
        m = PHYSICS[name]
        return {
            "max_speed": m.no_load_speed / m.rad_per_tick,
            "speed_unit": m.speed_rad_s_per_unit / m.rad_per_tick,
            "time_constant": lag.get(sid, 0.02),
        }

    servos = []
    for sid in range(1, 9):
        if sid <= 3 and sid in p2_joints:
            servos.append(EmulatedServo(sid, 2.0, 4096, 116, 132, 64, 4, 321, **speeds("MX-106(2.0)", sid)))
        elif sid <= 3:
            servos.append(EmulatedServo(sid, 1.0, 4096, 30, 36, 24, 2, 320, **speeds("MX-106", sid)))
        else:
            servos.append(EmulatedServo(sid, 1.0, 1024, 30, 36, 24, 2, 12, **speeds("AX-12A", sid)))
    if not load:
        return EmulatedBus(servos)
    return EmulatedBus(servos, (lambda s: gravity_load(s, inertia=True)) if inertia else gravity_load)
