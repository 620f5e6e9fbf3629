"""Bench tools for the real bus (`bpm-control hardware scan | read | calibrate`). None of them
writes a register: no torque goes on, and the servos stay as they are."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import dynamixel_sdk as sdk

from bpm_control.hardware.config import BusConfig, ServoConfig, load_config
from bpm_control.hardware.dynamixel_plant import BUS_EXCEPTIONS, GRIPPER_JOINT, BusError, open_port, scan_bus


class Bus:
    """An open port and its packet handlers (a context manager)."""

    def __init__(self, port: str, config: BusConfig | str | None = None, baudrate: int | None = None) -> None:
        self.config = config if isinstance(config, BusConfig) else load_config(config)
        self.port_name = port
        self.port, self.latency_timer_ms = open_port(port, baudrate or self.config.baudrate)
        self.handlers = {p: sdk.PacketHandler(p) for p in self.config.protocols}

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc) -> None:
        self.port.closePort()

    def servo_angle(self, s: ServoConfig) -> tuple[float, bool]:
        """(servo angle in rad from its centre tick, torque enabled) — reads only."""
        handler = self.handlers[s.model.protocol]
        read = handler.read2ByteTxRx if s.model.present_size == 2 else handler.read4ByteTxRx
        try:
            value, result, _ = read(self.port, s.id, s.model.present_position)
            torque, result_t, _ = handler.read1ByteTxRx(self.port, s.id, s.model.torque_enable)
        except BUS_EXCEPTIONS as exc:
            raise BusError(
                f"reading servo {s.id}: the serial adapter raised {type(exc).__name__}: {exc}"
            ) from exc
        if result != sdk.COMM_SUCCESS or result_t != sdk.COMM_SUCCESS:
            raise BusError(f"servo {s.id} (joint {s.joint}) does not answer: {handler.getTxRxResult(result)}")
        if s.model.present_size == 4 and value >= 1 << 31:
            value -= 1 << 32
        return s.model.ticks_to_rad(value), bool(torque)


def scan(port: str, config: BusConfig | str | None = None) -> dict:
    """Ping every configured servo and check its model number; never writes."""
    with Bus(port, config) as bus:
        rows = scan_bus(bus.port, bus.handlers, bus.config.servos, bus.config.retries)
        return {
            "port": port,
            "latency_timer_ms": bus.latency_timer_ms,
            "servos": rows,
            "ok": all(r["ok"] for r in rows),
        }


def read(port: str, config: BusConfig | str | None = None) -> dict:
    """Joint angles (degrees; the gripper in mm) from the encoders, with each servo's torque state;
    no register is written, so an arm with torque off stays limp."""
    with Bus(port, config) as bus:
        out = []
        for s in bus.config.servos:
            angle, torque = bus.servo_angle(s)
            if s.joint == GRIPPER_JOINT:
                value = (
                    1000
                    * (angle - bus.config.gripper_closed_rad)
                    * s.direction
                    / bus.config.gripper_rad_per_m
                )
                out.append({"joint": s.joint, "id": s.id, "opening_mm": value, "torque_on": torque})
            else:
                out.append(
                    {
                        "joint": s.joint,
                        "id": s.id,
                        "angle_deg": math.degrees(s.servo_to_joint(angle)),
                        "servo_deg": math.degrees(angle),
                        "torque_on": torque,
                    }
                )
        return {"port": port, "latency_timer_ms": bus.latency_timer_ms, "joints": out}


def calibrate(port: str, out: str | Path, config: str | None = None) -> dict:
    """With the arm held by hand in the joint-zero pose (torque off), record each joint's servo
    angle as its zero offset into a copy of the configuration at `out` (the gripper keeps its own)."""
    out = Path(out)
    if config is not None and Path(config).resolve() == out.resolve():
        raise ValueError(f"--out {str(out)!r} is the configuration itself; calibrate writes a copy")
    with Bus(port, config) as bus:
        offsets = {}
        for s in bus.config.servos:
            if s.joint == GRIPPER_JOINT:
                continue
            angle, torque = bus.servo_angle(s)
            if torque:
                raise ValueError(
                    f"servo {s.id} (joint {s.joint}) has torque on: turn it off and pose the arm by hand"
                )
            offsets[s.joint] = math.degrees(angle)
        text = config_toml(bus.config, offsets)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, out)
    return {"out": str(out), "zero_offset_deg": offsets}


def config_toml(config: BusConfig, zero_offset_deg: dict[int, float]) -> str:
    """The configuration as TOML, with the given zero offsets (others as they were)."""
    lines = [
        "# bpm-control hardware calibrate: zero offsets recorded with the arm in its joint-zero pose",
        f"baudrate = {config.baudrate}",
        f'safe_state = "{config.safe_state}"',
        f"retries = {config.retries}",
        "",
        "[gripper]",
        f"closed_deg = {math.degrees(config.gripper_closed_rad):.4f}",
        f"rad_per_m = {config.gripper_rad_per_m}",
        "",
    ]
    for s in config.servos:
        offset = zero_offset_deg.get(s.joint, math.degrees(s.zero_offset))
        lines += [
            "[[servo]]",
            f"joint = {s.joint}",
            f"id = {s.id}",
            f'model = "{s.model.name}"',
            f"zero_offset_deg = {offset:.4f}",
            f"direction = {s.direction}",
            "",
        ]
    return "\n".join(lines)
