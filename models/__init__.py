"""What the arm is, plant-neutral: URDF and Pinocchio/coal model, scene, plant interface, fault model."""

from bpm_control.models.arm import Arm, CollisionPair
from bpm_control.models.fault_schedule import FaultSchedule
from bpm_control.models.faults import MODES, Fault, FaultSet
from bpm_control.models.plant import (
    DEFAULT_COMMAND_PERIOD,
    DEFAULT_DT,
    GRIPPER,
    NQ,
    Actuation,
    Command,
    Measurement,
    Plant,
)
from bpm_control.models.scene import HOME, OBJECT, TABLE, WORKSPACE_X, WORKSPACE_Y, Box

__all__ = [
    "Actuation",
    "Arm",
    "CollisionPair",
    "Box",
    "TABLE",
    "OBJECT",
    "WORKSPACE_X",
    "WORKSPACE_Y",
    "HOME",
    "Command",
    "Measurement",
    "Plant",
    "NQ",
    "GRIPPER",
    "DEFAULT_DT",
    "DEFAULT_COMMAND_PERIOD",
    "Fault",
    "FaultSet",
    "MODES",
    "FaultSchedule",
]
