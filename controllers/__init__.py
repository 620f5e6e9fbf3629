"""The QP safety layer: joint-space tracking under limits, torque bounds and distance margins.

Constraint families (limits, joint modes, margins), each a small class returning its bounds or rows
for the step (step.py); the planning model from the fault estimator's belief (planning.py); tracking
objective, fallback (recovery QP, brake), monitors and the fault-aware IK beside them.
"""

from bpm_control.controllers.config import QPConfig
from bpm_control.controllers.qp_controller import QPController
from bpm_control.controllers.result import ControlResult
from bpm_control.controllers.solver import DEFAULT_SOLVER
from bpm_control.estimation.fault_belief import FaultBelief
from bpm_control.estimation.fault_estimator import FaultEstimator

__all__ = ["QPController", "QPConfig", "ControlResult", "DEFAULT_SOLVER", "FaultEstimator", "FaultBelief"]
