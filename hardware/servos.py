"""Dynamixel servo models, their control tables and unit conversions (ROBOTIS e-manual)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from bpm_control.models.servo_models import PHYSICS


@dataclass(frozen=True)
class ServoModel:
    name: str
    protocol: float
    ticks: int  # position resolution: 0 .. ticks-1
    span_deg: float  # angle covered by 0 .. ticks-1
    center_tick: int  # the tick at joint zero before calibration
    speed_rpm_per_unit: float
    # control table addresses and sizes
    torque_enable: int
    goal_position: int
    goal_size: int
    present_position: int
    present_size: int
    model_number: int = 0  # what the servo reports at address 0 (2 bytes), checked before any torque
    # the block read every period: position and health (load, voltage, temperature) in one read
    status_address: int = 36
    status_size: int = 8
    hardware_error_address: int | None = None  # protocol 2.0: Hardware Error Status (1 B)

    def ticks_to_rad(self, ticks: int) -> float:
        return math.radians((ticks - self.center_tick) * self.span_deg / (self.ticks - 1))

    def rad_to_ticks(self, angle: float) -> int:
        """Nearest tick, clipped to the servo's range."""
        t = round(self.center_tick + math.degrees(angle) * (self.ticks - 1) / self.span_deg)
        return int(min(max(t, 0), self.ticks - 1))

    @property
    def lower_rad(self) -> float:
        return self.ticks_to_rad(0)

    @property
    def upper_rad(self) -> float:
        return self.ticks_to_rad(self.ticks - 1)

    def speed_units(self, rad_per_s: float) -> int:
        """Moving-speed register for |ω| (protocol 1.0: 1..1023, 0 would mean 'as fast as possible')."""
        rpm = abs(rad_per_s) * 60.0 / (2 * math.pi)
        return int(min(max(round(rpm / self.speed_rpm_per_unit), 1), 1023))


# Protocol 1.0 control table (AX-12A, MX-106 on 1.0 firmware): torque 24, goal 30 (2 B), moving speed
# 32 (2 B, right after the goal: both go out in one write), present position 36 (2 B).
# Protocol 2.0 (MX-106(2.0)): torque 64, goal 116 (4 B), present position 132 (4 B).
# Geometry and speed units come from the one per-model table the DART servo plant uses.
_AX, _MX = PHYSICS["AX-12A"], PHYSICS["MX-106"]
_MX2 = PHYSICS["MX-106(2.0)"]


def _rpm_per_unit(p) -> float:
    return p.speed_rad_s_per_unit * 60.0 / (2 * math.pi)


AX12A = ServoModel(
    "AX-12A",
    1.0,
    _AX.ticks,
    _AX.span_deg,
    _AX.center_tick,
    _rpm_per_unit(_AX),
    24,
    30,
    2,
    36,
    2,
    model_number=12,
    status_address=36,
    status_size=8,
)
MX106 = ServoModel(
    "MX-106",
    1.0,
    _MX.ticks,
    _MX.span_deg,
    _MX.center_tick,
    _rpm_per_unit(_MX),
    24,
    30,
    2,
    36,
    2,
    model_number=320,
    status_address=36,
    status_size=8,
)
# protocol 2.0 block 126..146: present load 126 (2 B), velocity 128, position 132 (4 B each), the two
# trajectories 136 / 140, input voltage 144 (2 B), temperature 146 (1 B)
MX106_P2 = ServoModel(
    "MX-106(2.0)",
    2.0,
    _MX2.ticks,
    _MX2.span_deg,
    _MX2.center_tick,
    _rpm_per_unit(_MX2),
    64,
    116,
    4,
    132,
    4,
    model_number=321,
    status_address=126,
    status_size=21,
    hardware_error_address=70,
)
MODELS = {m.name: m for m in (AX12A, MX106, MX106_P2)}

# Status-packet error bits, protocol 1.0
ERROR_BITS = {
    0x01: "input_voltage",
    0x02: "angle_limit",
    0x04: "overheating",
    0x08: "range",
    0x10: "checksum",
    0x20: "overload",
    0x40: "instruction",
}
# Protocol 2.0: the status packet's error byte is an alert flag (0x80: read Hardware Error Status)
# and, in its low 7 bits, the number of the instruction's error
HARDWARE_ALERT = 0x80
ERROR_NUMBERS_P2 = {
    1: "result_fail",
    2: "instruction",
    3: "crc",
    4: "data_range",
    5: "data_length",
    6: "data_limit",
    7: "access",
}
# Hardware Error Status bits, protocol 2.0 (address 70)
HARDWARE_ERROR_BITS = {
    0x01: "input_voltage",
    0x04: "overheating",
    0x08: "motor_encoder",
    0x10: "electrical_shock",
    0x20: "overload",
}


def decode_error(protocol: float, error: int) -> list[str]:
    """The names of a status packet's error byte (protocol 2.0: the alert flag and the error number)."""
    if protocol == 1.0:
        return [name for bit, name in ERROR_BITS.items() if error & bit]
    names = ["hardware_alert"] if error & HARDWARE_ALERT else []
    number = error & 0x7F
    if number:
        names.append(ERROR_NUMBERS_P2.get(number, f"error_{number}"))
    return names


def decode_hardware_error(status: int) -> list[str]:
    """The names of a protocol-2.0 Hardware Error Status register."""
    return [name for bit, name in HARDWARE_ERROR_BITS.items() if status & bit]


def _signed(value: int, bits: int) -> int:
    return value - (1 << bits) if value & (1 << (bits - 1)) else value


def decode_status(block: bytes, protocol: float = 1.0) -> dict[str, float]:
    """The status block a servo returns every period: present position (ticks), load (% of the
    torque limit, signed), input voltage (V), temperature (°C).

    Protocol 1.0, registers 36..43: position, speed, load (sign in bit 10, 0.1 % units), voltage
    (0.1 V), temperature. Protocol 2.0 (MX-106(2.0)), 126..146: load (signed, 0.1 %), velocity,
    position (signed 4 B), two trajectories, voltage (0.1 V), temperature."""
    if protocol == 1.0:
        raw = block[4] | block[5] << 8
        load = -(raw & 0x3FF) if raw & 0x400 else raw & 0x3FF
        return {
            "position": block[0] | block[1] << 8,
            "load_percent": load / 10.23,
            "voltage_v": block[6] / 10.0,
            "temperature_c": float(block[7]),
        }
    load = _signed(block[0] | block[1] << 8, 16)
    position = _signed(int.from_bytes(block[6:10], "little"), 32)
    return {
        "position": position,
        "load_percent": load / 10.0,
        "voltage_v": (block[18] | block[19] << 8) / 10.0,
        "temperature_c": float(block[20]),
    }
