"""What the arm's state and faults are believed to be, from its sensors: the camera model (what the
plant's hand pose becomes as an observation), the frozen-joint evidence, the offset fit, the
imprecision bound, and the `FaultEstimator` that joins them into a `FaultBelief`.

It sits between the plants and the controllers: it reads `Measurement`s and the commands sent, and
knows nothing of the QP that plans with its belief (the plant's actuation is an argument).
"""

from bpm_control.estimation.camera import Camera, PoseFrame
from bpm_control.estimation.fault_belief import FaultBelief
from bpm_control.estimation.fault_estimator import FaultEstimator

__all__ = ["Camera", "FaultBelief", "FaultEstimator", "PoseFrame"]
