"""The QP safety layer: joint-space tracking under limits, torque bounds and distance margins."""
from bpm_control.controllers.qp_controller import DEFAULT_SOLVER, QPController
from bpm_control.controllers.result import ControlResult

__all__ = ["QPController", "ControlResult", "DEFAULT_SOLVER"]
