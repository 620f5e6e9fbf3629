"""The hardware plant: Dynamixel servos on one bus, behind the same Plant protocol as DART."""

from bpm_control.hardware.config import BusConfig, ServoConfig, load_config
from bpm_control.hardware.dynamixel_plant import BusError, DynamixelPlant
from bpm_control.hardware.servos import AX12A, MODELS, MX106, MX106_P2

__all__ = [
    "DynamixelPlant",
    "BusError",
    "BusConfig",
    "ServoConfig",
    "load_config",
    "AX12A",
    "MX106",
    "MX106_P2",
    "MODELS",
]
