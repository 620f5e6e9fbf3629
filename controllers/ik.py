"""Fault-aware inverse kinematics with casadi/IPOPT: servo angles that put the hand on a target when
some joints are offset (the link sits q_s + δ) or frozen (fixed at their true angle)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from bpm_control.models import HOME, Arm, FaultSet

IPOPT_OPTIONS: dict[str, Any] = {
    "ipopt.print_level": 0,
    "print_time": False,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-10,
    "ipopt.max_iter": 200,
}


def symbolic_fk(arm: Arm) -> ca.Function:
    """fk(q) -> (position, rotation) of the end-effector frame, built from the Pinocchio model."""
    model = arm.model
    q = ca.SX.sym("q", model.nq)
    frame = model.frames[model.getFrameId(arm.ee_frame)]
    chain, j = [], frame.parentJoint
    while j > 0:
        chain.append(j)
        j = model.parents[j]
    R, p = ca.SX.eye(3), ca.SX.zeros(3)
    for j in reversed(chain):
        M = model.jointPlacements[j]
        p = p + R @ ca.DM(M.translation)
        R = R @ ca.DM(M.rotation)
        name = model.joints[j].shortname()
        axis = {"JointModelRX": [1, 0, 0], "JointModelRY": [0, 1, 0], "JointModelRZ": [0, 0, 1]}.get(name)
        if axis is None:
            raise ValueError(f"symbolic FK supports RX/RY/RZ joints on the arm chain, found {name}")
        K = ca.skew(ca.DM(axis))
        angle = q[model.joints[j].idx_q]
        R = R @ (ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * K @ K)
    p = p + R @ ca.DM(frame.placement.translation)
    R = R @ ca.DM(frame.placement.rotation)
    return ca.Function("fk", [q], [p, R])


class FaultAwareIK:
    """min |p(q_s + δ) − p*|² + w·(1 + z(q_s + δ)·down) + ε|q_s − q_ref|², within servo and link limits;
    with `max_tilt_deg` the approach axis is also kept within that angle of straight down."""

    def __init__(
        self,
        arm: Arm,
        orientation_weight: float = 1e-3,
        regularization: float = 1e-8,
        max_tilt_deg: float | None = None,
    ) -> None:
        self.arm = arm
        fk = symbolic_fk(arm)
        n = arm.nq
        qs = ca.SX.sym("qs", n)
        delta = ca.SX.sym("delta", n)
        target = ca.SX.sym("target", 3)
        q_ref = ca.SX.sym("q_ref", n)
        p, R = fk(qs + delta)
        approach_down = 1 + R[2, 2]  # 0 when the approach axis (z) points straight down
        f = (
            ca.sumsqr(p - target)
            + orientation_weight * approach_down
            + regularization * ca.sumsqr(qs - q_ref)
        )
        g = qs + delta if max_tilt_deg is None else ca.vertcat(qs + delta, R[2, 2])
        nlp = {"x": qs, "p": ca.vertcat(delta, target, q_ref), "f": f, "g": g}
        self.solver = ca.nlpsol("fault_aware_ik", "ipopt", nlp, IPOPT_OPTIONS)
        self.fk = fk
        self._tilt_bound = None if max_tilt_deg is None else -float(np.cos(np.radians(max_tilt_deg)))

    def solve(
        self,
        target: np.ndarray,
        faults: FaultSet,
        q_start: np.ndarray,
        frozen_at: dict[int, float] | None = None,
        starts: tuple[np.ndarray, ...] = (),
    ) -> tuple[np.ndarray, float]:
        """Servo angles that put the hand at `target` under `faults`, from `q_start`, HOME and
        `starts`; returns (q_s, position error), the error inf where the tilt bound is not met."""
        return min(self.candidates(target, faults, q_start, frozen_at, starts), key=lambda c: c[1])

    def candidates(
        self,
        target: np.ndarray,
        faults: FaultSet,
        q_start: np.ndarray,
        frozen_at: dict[int, float] | None = None,
        starts: tuple[np.ndarray, ...] = (),
    ) -> list[tuple[np.ndarray, float]]:
        """One IK solution (q_s, position error) per start: `q_start`, HOME, then `starts`."""
        arm = self.arm
        delta = faults.offset_vector(arm.nq)
        lbx, ubx = arm.lower.copy(), arm.upper.copy()
        for f in faults.of_mode("frozen"):
            angle = (frozen_at or {}).get(
                f.joint, f.magnitude if f.magnitude is not None else q_start[f.index]
            )
            lbx[f.index] = ubx[f.index] = angle
        lbg, ubg = arm.lower, arm.upper
        if self._tilt_bound is not None:
            lbg, ubg = np.r_[lbg, -1.0], np.r_[ubg, self._tilt_bound]
        out = []
        for start in (q_start, HOME, *starts):
            x0 = np.clip(start, lbx, ubx)
            sol = self.solver(x0=x0, p=np.r_[delta, target, x0], lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            q = np.array(sol["x"]).reshape(-1)
            p, R = self.fk(q + delta)
            err = float(np.linalg.norm(np.array(p).reshape(-1) - target))
            if self._tilt_bound is not None and float(R[2, 2]) > self._tilt_bound + 1e-4:
                err = np.inf
            out.append((q, err))
        return out
