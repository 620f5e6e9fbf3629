"""The arm: its URDF, its Pinocchio model (kinematics, dynamics, coal distances) and the scene."""
from bpm_control.models.arm import Arm, CollisionPair
from bpm_control.models.scene import OBJECT, TABLE, WORKSPACE_X, WORKSPACE_Y, Box

__all__ = ["Arm", "CollisionPair", "Box", "TABLE", "OBJECT", "WORKSPACE_X", "WORKSPACE_Y"]
