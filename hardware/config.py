"""The bus configuration and calibration file (TOML): servo IDs, models, zero offsets, directions."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from bpm_control.hardware.servos import MODELS, ServoModel


@dataclass(frozen=True)
class ServoConfig:
    joint: int  # 1..8 (8 = gripper)
    id: int
    model: ServoModel
    zero_offset: float  # servo angle (rad) at joint angle 0
    direction: int  # +1 or −1

    def joint_to_servo(self, q: float) -> float:
        return self.direction * q + self.zero_offset

    def servo_to_joint(self, angle: float) -> float:
        return (angle - self.zero_offset) * self.direction


@dataclass(frozen=True)
class BusConfig:
    baudrate: int
    servos: tuple[ServoConfig, ...]
    gripper_closed_rad: float  # servo angle of the gripper servo at opening 0 m
    gripper_rad_per_m: float  # servo radians per metre of opening
    safe_state: str  # "hold" or "torque_off"
    retries: int

    @property
    def protocols(self) -> set[float]:
        return {s.model.protocol for s in self.servos}


def load_config(path: str | Path | None = None) -> BusConfig:
    """Read a calibration file; the default is the paper's arm (IDs 1–8, protocol 1.0, 1 Mbps)."""
    if path is None:
        text = (resources.files("bpm_control.hardware") / "default_arm.toml").read_text()
        where = "default_arm.toml"
    else:
        p = Path(path)
        if not p.is_file():
            raise ValueError(f"bus configuration not found: {str(p)!r}")
        text, where = p.read_text(), str(p)
    try:
        raw = tomllib.loads(text)
        servos = []
        for s in raw["servo"]:
            if s["model"] not in MODELS:
                raise ValueError(f"unknown servo model {s['model']!r} (known: {', '.join(MODELS)})")
            direction = int(s.get("direction", 1))
            if direction not in (1, -1):
                raise ValueError(f"direction of joint {s['joint']} must be 1 or -1, got {direction}")
            servos.append(
                ServoConfig(
                    int(s["joint"]),
                    int(s["id"]),
                    MODELS[s["model"]],
                    math.radians(float(s.get("zero_offset_deg", 0.0))),
                    direction,
                )
            )
        joints = sorted(s.joint for s in servos)
        if joints != list(range(1, 9)):
            raise ValueError(f"the bus must carry joints 1..8 once each, got {joints}")
        if len({s.id for s in servos}) != len(servos):
            raise ValueError("servo IDs must be distinct")
        safe = raw.get("safe_state", "hold")
        if safe not in ("hold", "torque_off"):
            raise ValueError(f"safe_state must be 'hold' or 'torque_off', got {safe!r}")
        grip = raw.get("gripper", {})
        return BusConfig(
            int(raw.get("baudrate", 1_000_000)),
            tuple(sorted(servos, key=lambda s: s.joint)),
            math.radians(float(grip.get("closed_deg", 0.0))),
            float(grip.get("rad_per_m", 40.0)),
            safe,
            int(raw.get("retries", 3)),
        )
    except (KeyError, TypeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"malformed bus configuration {where}: {exc}") from exc
