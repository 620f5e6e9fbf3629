"""Test helpers: a computed-torque PD tracker (the stand-in for the QP controller) and runners."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bpm_control import Arm
from bpm_control.sim import Command, Measurement


def computed_torque(arm: Arm, m: Measurement, q_target: np.ndarray, kp: float = 100.0) -> Command:
    """τ = M(q)(Kp e − Kd q̇) + h(q, q̇) + damping·q̇ on Pinocchio's model."""
    kd = 2 * np.sqrt(kp)
    qdd = kp * (q_target - m.q) - kd * m.dq
    tau = pin.rnea(arm.model, arm.data, m.q, m.dq, qdd) + arm.model.damping * m.dq
    return Command(q_des=q_target, tau=tau)
