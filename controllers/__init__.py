"""The QP safety layer: joint-space tracking under limits, torque bounds and distance margins.

One constraint family per module (limits, torque, margins), each a function returning its bounds or
rows; the fault estimator and its belief, which the QP plans with; tracking objective, fallback
(recovery QP, brake), monitors and the fault-aware IK beside them.
"""

from bpm_control.controllers.config import QPConfig
from bpm_control.controllers.qp_controller import QPController
from bpm_control.controllers.result import ControlResult
from bpm_control.controllers.solver import DEFAULT_SOLVER
from bpm_control.estimation.fault_belief import FaultBelief
from bpm_control.estimation.fault_estimator import FaultEstimator

__all__ = ["QPController", "QPConfig", "ControlResult", "DEFAULT_SOLVER", "FaultEstimator", "FaultBelief"]
