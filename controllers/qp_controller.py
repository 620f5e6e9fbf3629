"""The QP joint-space tracking controller: the safety layer between the policy and the plant.

Each inner step solves, in joint accelerations q̈ (nv = 8),

    min ½‖q̈ − q̈_ref‖² + ½·reg·‖q̈‖²,    q̈_ref = Kp (q* − q) − Kd q̇
    s.t. v_lo ≤ q̇ + q̈·dt ≤ v_up                 (position limits with braking, velocity limits)
         −τ_max ≤ M(q) q̈ + h(q, q̇) ≤ τ_max       (torque limits; frozen joints' rows dropped)
         J_d (q̇ + q̈·dt) ≥ −min(√(2a_d(d − d_s)), (d − d_s)/τ_d)   (self / table margins, near pairs)
         q̈_i = 0 for frozen joints                (declared, or found by the stall detector)

If the torque limits cannot honour a margin in one step (after a model error, say), a recovery QP
minimises the margin violation first and tracking second. It returns τ = M q̈ + h for torque-driven plants, with q_des / dq_des (one step ahead) for
position-servo plants. A failed solve gives a brake command, flagged, never an exception.
"""
from __future__ import annotations

import time
from typing import Iterable

import numpy as np
import pinocchio as pin
from qpsolvers import available_solvers, solve_qp
from scipy import sparse

from bpm_control.controllers.limits import next_velocity_bounds
from bpm_control.controllers.margins import damper_rows
from bpm_control.controllers.monitors import MismatchMonitor, StallDetector
from bpm_control.controllers.result import ControlResult
from bpm_control.models.arm import Arm
from bpm_control.sim.dart_plant import DEFAULT_DT
from bpm_control.sim.types import Command, Measurement

DEFAULT_SOLVER = "daqp"  # chosen by measurement (bench): see README and notes
SOLVER_OPTIONS = {
    "osqp": dict(eps_abs=1e-6, eps_rel=1e-6, polishing=False, max_iter=4000),
    "proxqp": dict(eps_abs=1e-6, eps_rel=1e-9, max_iter=10_000),
}
WARM_STARTED = {"osqp", "proxqp"}
SPARSE_ONLY = {"osqp", "clarabel", "scs", "ecos", "highs", "piqp"}


class QPController:
    """Joint-space tracking on Pinocchio dynamics under limits, torque bounds and distance margins."""

    def __init__(
        self,
        arm: Arm,
        dt: float = DEFAULT_DT,
        solver: str = DEFAULT_SOLVER,
        kp: float | np.ndarray = 2500.0,
        kd: float | np.ndarray | None = None,
        regularization: float = 1e-4,
        margin: float = 0.01,
        detection_distance: float = 0.10,
        damper_time: float = 0.05,
        approach_brake: float = 10.0,
        a_brake: float | np.ndarray = 10.0,
        speed_scale: float = 0.6,
        torque_scale: float = 0.95,
        frozen_joints: Iterable[int] = (),
        stall_detection: bool = True,
        mismatch_monitor: bool = True,
        mismatch_threshold: float = 0.01,
        hidden_fault_margin: float = 0.04,
        hidden_fault_speed_scale: float = 0.5,
        hidden_fault_ramp: float = 0.2,
        hidden_fault_hold: float = 2.0,
        recovery_tracking_weight: float = 1e-6,
        gripper_servo: bool = False,
        gripper_gain: float = 2000.0,
        gripper_damping: float = 20.0,
    ) -> None:
        if solver not in available_solvers:
            raise ValueError(f"QP solver {solver!r} is not installed; available: {', '.join(available_solvers)}")
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if damper_time <= dt:
            raise ValueError(f"damper_time={damper_time} must exceed dt={dt} for the margin to hold")
        self.arm, self.dt, self.solver = arm, float(dt), solver
        nv = arm.model.nv
        self.kp = np.broadcast_to(np.asarray(kp, float), (nv,)).copy()
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else np.broadcast_to(np.asarray(kd, float), (nv,)).copy()
        self.margin, self.detection_distance, self.damper_time = margin, detection_distance, damper_time
        self.approach_brake = approach_brake
        self.a_brake = np.broadcast_to(np.asarray(a_brake, float), (nv,)).copy()
        self.speed_scale, self.torque_scale = speed_scale, torque_scale
        self.mismatch_threshold = mismatch_threshold
        self.hidden_fault_margin = hidden_fault_margin
        self.hidden_fault_speed_scale = hidden_fault_speed_scale
        self.hidden_fault_ramp, self.hidden_fault_hold = hidden_fault_ramp, hidden_fault_hold
        self._hidden_level, self._residual_peak = 0.0, 0.0
        self.recovery_tracking_weight = recovery_tracking_weight
        self.gripper_servo, self.gripper_gain, self.gripper_damping = gripper_servo, gripper_gain, gripper_damping
        self.use_mismatch_monitor = mismatch_monitor
        self.use_stall_detection = stall_detection
        self.declared_frozen = np.zeros(nv, dtype=bool)
        self.declare_frozen(frozen_joints)
        self.stall = StallDetector(nv, self.dt)
        self.monitor = MismatchMonitor(arm, mismatch_threshold)
        self._P = np.eye(nv) * (1.0 + regularization)
        self._tau_max = arm.effort_limit * torque_scale
        self._lower, self._upper, self._vmax = arm.lower, arm.upper, arm.velocity_limit
        self._damping = arm.model.damping.copy()
        self._lower_triangle = np.tril_indices(nv, -1)
        self._x_prev: np.ndarray | None = None
        self.last_result: ControlResult | None = None

    # --- public --------------------------------------------------------------------------------
    def declare_frozen(self, joints: Iterable[int]) -> None:
        """Tell the controller that these joints (numbered 1..7) are locked."""
        for j in joints:
            if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 1 <= j <= 7:
                raise ValueError(f"frozen joint must be 1..7, got {j!r}")
            self.declared_frozen[j - 1] = True

    def reset(self) -> None:
        """Forget the stall history and the warm start (a new episode); declared joints stay."""
        self.stall.reset()
        self._hidden_level, self._residual_peak = 0.0, 0.0
        self._x_prev = None
        self.last_result = None

    def command(self, measurement: Measurement, q_target: np.ndarray) -> Command:
        """The safe command for this inner step (see `solve` for the full result)."""
        return self.solve(measurement, q_target).command

    def solve(self, measurement: Measurement, q_target: np.ndarray) -> ControlResult:
        t0 = time.perf_counter()
        arm, model, data, dt = self.arm, self.arm.model, self.arm.data, self.dt
        nv = model.nv
        q_star = arm.check_q(q_target, "q_target")
        q, dq = measurement.q, measurement.dq
        frozen = self.declared_frozen.copy()
        if self.use_stall_detection:
            frozen |= self.stall.observe(q)

        M = pin.crba(model, data, q).copy()
        M[self._lower_triangle] = M.T[self._lower_triangle]  # CRBA fills the upper triangle only
        h = pin.nonLinearEffects(model, data, q, dq) + self._damping * dq  # URDF joint damping
        t_dyn = time.perf_counter()
        rows = arm.distance_rows(q, self.detection_distance)  # also FK at q for the monitor
        t_dist = time.perf_counter()
        residual = 0.0
        if measurement.ee_pose is not None and self.use_mismatch_monitor:
            residual = self.monitor.residual(measurement.ee_pose[0])
        hidden = residual > self.mismatch_threshold
        margin, speed = self._hidden_fault_response(hidden, residual)

        v_lo, v_up = next_velocity_bounds(q, self._lower, self._upper, self._vmax * speed, self.a_brake, dt)
        lb = (v_lo - dq) / dt
        ub = (v_up - dq) / dt
        lb[frozen] = 0.0
        ub[frozen] = 0.0
        q_ref = self.kp * (q_star - q) - self.kd * dq
        q_ref[frozen] = 0.0
        free = ~frozen
        Mf, hf, tmax = M[free], h[free], self._tau_max[free]
        G_tau = np.vstack([Mf, -Mf])
        h_tau = np.concatenate([tmax - hf, tmax + hf])
        Gd, hd = damper_rows(rows, dq, margin, self.damper_time, self.approach_brake, dt)
        t1 = time.perf_counter()

        # 1) the hard QP; 2) if infeasible, margins become soft (least violation, then tracking);
        # 3) if that fails too, the brake.
        status = "ok"
        z = self._solve(self._P, -q_ref, np.vstack([G_tau, Gd]), np.concatenate([h_tau, hd]), lb, ub)
        slack = np.zeros(len(hd))
        if z is None and len(hd):
            k = len(hd)
            P = np.zeros((nv + k, nv + k))
            P[:nv, :nv] = self._P * self.recovery_tracking_weight
            P[nv:, nv:] = np.eye(k)
            c = np.concatenate([-q_ref * self.recovery_tracking_weight, np.zeros(k)])
            G = np.block([[G_tau, np.zeros((len(G_tau), k))], [Gd, -np.eye(k)]])
            z = self._solve(P, c, G, np.concatenate([h_tau, hd]), np.r_[lb, np.zeros(k)], np.r_[ub, np.full(k, np.inf)])
            if z is not None:
                status, slack = "recovery", z[nv:]
        t2 = time.perf_counter()
        fallback = z is None
        if fallback:
            x = self._brake_acceleration(M, h, dq, frozen)
            status = "brake"
        else:
            x = z[:nv]
        # A frozen joint's row is the torque that holds it still: ignored by a really locked joint,
        # and it keeps a wrongly suspected one from dropping under gravity.
        tau = np.clip(M @ x + h, -self._tau_max, self._tau_max)
        if self.gripper_servo:
            # The gripper servo closes its own position loop: blocked by an object it squeezes with
            # up to its force limit, which computed torque on a 15 g jaw would never do.
            tau[7] = np.clip(self.gripper_gain * (q_star[7] - q[7]) - self.gripper_damping * dq[7],
                             -self._tau_max[7], self._tau_max[7])
        v_next = dq + x * dt
        if fallback:
            command = Command(q_des=q, dq_des=np.zeros_like(q), tau=tau)
        else:
            command = Command(q_des=q + v_next * dt, dq_des=v_next, tau=tau)
        self._x_prev = None if status != "ok" else x
        if self.use_stall_detection:
            self.stall.commanded(v_next)

        tol = 1e-6
        active_pairs = np.zeros(0, dtype=int)
        if len(hd) and not fallback:
            active_pairs = rows.pair_index[(hd - Gd @ x < 1e-6 * (1 + np.abs(hd))) | (slack > 1e-9)]
        active_torque = np.zeros_like(frozen)
        active_torque[free] = np.abs(tau[free]) >= tmax - 1e-6
        vcap = self._vmax * speed
        at_lo, at_hi = (x <= lb + tol) & free, (x >= ub - tol) & free
        by_velocity = (at_lo & (v_lo <= -vcap + tol)) | (at_hi & (v_up >= vcap - tol))
        result = ControlResult(
            command=command,
            qdd=x,
            fallback=fallback,
            status=status,
            active_position=(at_lo | at_hi) & ~by_velocity,
            active_velocity=by_velocity,
            active_torque=active_torque,
            active_pairs=active_pairs,
            frozen=frozen,
            min_distance=float(rows.distance.min()) if len(rows.distance) else float("inf"),
            max_slack=float(slack.max()) if len(slack) else 0.0,
            residual=residual,
            hidden_fault=hidden,
            timings={"dynamics": t_dyn - t0, "distances": t_dist - t_dyn, "build": t1 - t_dist, "solve": t2 - t1},
        )
        self.last_result = result
        return result

    def _hidden_fault_response(self, hidden: bool, residual: float) -> tuple[float, float]:
        """Margin and speed scale under the mismatch monitor, ramped over `hidden_fault_ramp` s
        (a step change would ask the arm for a violent move) and held while the evidence lasts."""
        step = self.dt / self.hidden_fault_ramp
        self._hidden_level = min(1.0, self._hidden_level + step) if hidden else max(0.0, self._hidden_level - step)
        decay = np.exp(-self.dt / self.hidden_fault_hold)
        self._residual_peak = max(residual, self._residual_peak * decay)
        widen = self._hidden_level * min(self._residual_peak, self.hidden_fault_margin)
        slow = 1.0 - self._hidden_level * (1.0 - self.hidden_fault_speed_scale)
        return self.margin + widen, self.speed_scale * slow

    def _solve(self, P: np.ndarray, c: np.ndarray, G: np.ndarray, h: np.ndarray, lb: np.ndarray,
               ub: np.ndarray) -> np.ndarray | None:
        kwargs = dict(SOLVER_OPTIONS.get(self.solver, {}))
        if self.solver in WARM_STARTED and self._x_prev is not None and len(self._x_prev) == len(c):
            kwargs["initvals"] = self._x_prev
        if self.solver in SPARSE_ONLY:
            P, G = sparse.csc_matrix(P), sparse.csc_matrix(G)
        try:
            z = solve_qp(P, c, G, h, lb=lb, ub=ub, solver=self.solver, **kwargs)
        except Exception:  # noqa: BLE001 — a solver failure is handled like infeasibility
            return None
        if z is None or not np.all(np.isfinite(z)):
            return None
        return z

    # --- fallback ------------------------------------------------------------------------------
    def _brake_acceleration(self, M: np.ndarray, h: np.ndarray, dq: np.ndarray, frozen: np.ndarray) -> np.ndarray:
        """Decelerate to rest over a few periods, within the torque limits (then hold)."""
        x = -dq / (5.0 * self.dt)
        x[frozen] = 0.0
        tau = np.clip(M @ x + h, -self._tau_max, self._tau_max)
        free = ~frozen
        # the acceleration the clipped torques actually give, for the locked chain
        xf = np.zeros_like(x)
        if free.any():
            xf[free] = np.linalg.solve(M[np.ix_(free, free)], (tau - h)[free])
        return xf
