"""The QP joint-space tracking controller: the safety layer between the policy and the plant.

Each inner step solves, in joint accelerations q̈ (nv = 8),

    min ½‖q̈ − q̈_ref‖² + ½·reg·‖q̈‖²,    q̈_ref = Kp (q* − q) − Kd q̇          (tracking.py)
    s.t. v_lo ≤ q̇ + q̈·dt ≤ v_up           (position limits with braking, velocity limits: limits.py)
         −τ_max ≤ M(q) q̈ + h(q, q̇) ≤ τ_max  (torque limits, locked joints' rows dropped: limits.py)
         J_d (q̇ + q̈·dt) ≥ −min(√(2a_d(d − d_s)), (d − d_s)/τ_d)   (self / table margins: margins.py)
         q̈_i = 0 for locked joints          (declared, or believed frozen); probed and unproven
                                            joints move gently (joint_modes.py)

Each constraint family is one small class with one interface (step.py); `solve` builds the step's
state and loops over them.

It plans with the fault belief (fault_estimator.py): kinematics, distances, dynamics and the physical
joint limits at encoder + estimated offset; margins and limits widened by how far the true link
angles may be from that model (|J_d|·u: the offset's uncertainty, an imprecise joint's bound once it
moved); frozen joints locked with hysteresis and re-probed only with a small motion that is safe
whether they are frozen or free; while the belief does not explain the camera, wider margins and
lower speed. `estimator=None` plans with the encoders as they read (stall detector and mismatch
monitor only), for comparison.

If the torque limits cannot honour a margin in one step (after a model error, say), a recovery QP
minimises the margin violation first and tracking second; if that fails too, a defined brake
(fallback.py) that also holds the arm where it began braking, flagged, never an exception. It
returns τ = M q̈ + h for torque-driven plants, with q_des / dq_des (one step ahead) for
position-servo plants.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

import numpy as np
import pinocchio as pin

from bpm_control.controllers.config import SERVO_SETTINGS, QPConfig, per_joint
from bpm_control.controllers.disturbance import DisturbanceObserver
from bpm_control.controllers.fallback import (
    brake_acceleration,
    brake_solve,
    recovery_solve,
)
from bpm_control.controllers.hidden_fault import HiddenFaultResponse
from bpm_control.controllers.joint_modes import GentleJoints, ProbedJoints
from bpm_control.controllers.limits import JointLimits, TorqueLimits
from bpm_control.controllers.margins import DistanceMargins, SampledMargins
from bpm_control.controllers.monitors import MismatchMonitor, StallDetector
from bpm_control.controllers.planning import PlanningModel, believed_model, blind_model
from bpm_control.controllers.result import ActiveSets, ControlResult, active_sets
from bpm_control.controllers.servo_reach import ServoReach
from bpm_control.controllers.solver import DEFAULT_SOLVER, QPSolver
from bpm_control.controllers.step import BoundFamily, Bounds, RowFamily, StepProblem, StepState
from bpm_control.controllers.tracking import reference_acceleration, tracking_objective
from bpm_control.controllers.velocity_tracking import VelocityTracking
from bpm_control.estimation.camera import Camera, PoseFrame
from bpm_control.estimation.encoder_history import EncoderHistory
from bpm_control.estimation.fault_belief import FaultBelief
from bpm_control.estimation.fault_estimator import TAKE_FRAME, FaultEstimator, TakeFrame
from bpm_control.models.arm import Arm
from bpm_control.models.gripper_servo import GripperServo
from bpm_control.models.linalg import clamp
from bpm_control.models.plant import (
    DEFAULT_DT,
    GRIPPER,
    Actuation,
    Command,
    Measurement,
)
from bpm_control.models.servo_models import ServoBank

JAW_FEEDBACK = 0.5  # fraction of the jaw's speed error corrected in one period


class QPController:
    """Joint-space tracking on Pinocchio dynamics under limits, torque bounds and distance margins.

    `config` holds every setting (QPConfig); any QPConfig field may also be given as a keyword.
    `estimator`: the fault estimator the QP plans with ("default": a FaultEstimator seeing the hand
    through `camera`, the default camera if None; any object with `update(measurement, command,
    frame) -> FaultBelief`, `reset()`, `declare_frozen(mask)` and `probe_duration`; None: plan blind
    with the encoders).
    """

    def __init__(
        self,
        arm: Arm,
        dt: float = DEFAULT_DT,
        solver: str = DEFAULT_SOLVER,
        config: QPConfig | None = None,
        frozen_joints: Iterable[int] = (),
        estimator: Any = "default",
        camera: Camera | None = None,
        **settings: Any,
    ) -> None:
        self.config = c = QPConfig.with_overrides(config, settings)
        c.check(dt)
        self.arm, self.dt = arm, float(dt)
        self.qp = QPSolver(solver)
        self.solver = solver
        nv = arm.model.nv
        self.kp = per_joint(c.kp, nv, "kp")
        self.kd = 2.0 * np.sqrt(self.kp) if c.kd is None else per_joint(c.kd, nv, "kd")
        self.a_brake = per_joint(c.a_brake, nv, "a_brake")
        # a position servo (the leading set-point) does not move its link as planned: the estimator
        # must know which actuation it watches
        self.actuation = actuation = Actuation.SERVO if c.setpoint == "leading" else Actuation.TORQUE
        # one camera: the estimator's, or, blind, the mismatch monitor's (each frame against the
        # encoders at its capture, its residual held until the next frame)
        self.camera = camera if camera is not None else Camera()
        self.estimator = (
            FaultEstimator(arm, self.dt, camera=self.camera, actuation=actuation)
            if isinstance(estimator, str) and estimator == "default"
            else estimator
        )
        self._encoders = EncoderHistory.for_camera(self.camera, self.dt)
        self._blind_seen = 0.0
        self.belief: FaultBelief | None = None
        self.declared_frozen = np.zeros(nv, dtype=bool)
        self.declare_frozen(frozen_joints)
        self.stall = StallDetector(nv, self.dt)
        self.monitor = MismatchMonitor(arm, c.mismatch_threshold)
        self.hidden_response = HiddenFaultResponse(c, self.dt)
        self._tau_max = arm.effort_limit * c.torque_scale
        self._speed_limit = arm.velocity_limit.copy()  # the joints' own: what the brake never exceeds
        self._velocity_limit = arm.velocity_limit.copy()  # × speed scale: what the QP plans with
        self._velocity_limit[GRIPPER] *= c.gripper_speed_scale / c.speed_scale
        self._damping = arm.model.damping.copy()
        # the gain and the residual margin need the plan to be what moves the joint (computed torque);
        # the jaw's own feedback moves it off its plan on purpose, so it gives no gain evidence
        feedback = c.tracking_feedback and actuation is Actuation.TORQUE
        min_change = 0.02 * self._speed_limit
        min_change[GRIPPER] = np.inf
        self.velocity_tracking = VelocityTracking(
            self._speed_limit,
            min_change,
            gain_floor=c.tracking_gain_floor if feedback else np.inf,
            window=c.tracking_window,
            hold=c.tracking_window,
            brake_scale=c.hidden_fault_speed_scale,
            margin=feedback,
        )
        self._lower, self._upper = arm.lower, arm.upper
        self._lower_triangle = np.tril_indices(nv, -1)
        self._last_command: Command | None = None
        self._last_good_q: np.ndarray | None = None
        self._planned_jaw_speed: float | None = None
        self._gripper = GripperServo(
            arm.velocity_limit[GRIPPER], c.gripper_gain, c.gripper_damping, float(self._tau_max[GRIPPER])
        )
        self._observer: DisturbanceObserver | None = None
        # how far each joint travelled since the brake began (its measured velocity integrated: the
        # encoders jump with an imprecise joint's draws, the planning model with each new fit)
        self._brake_travel: np.ndarray | None = None
        self._since_brake = 0
        self._setpoint: np.ndarray | None = None  # the leading set-point (servo plants)
        # the servos' loop constants, and their own references as they run them, from the goals and
        # speeds sent (servo plants)
        self._servos = ServoBank(c.servo_models)
        self._servos_started = False
        self.last_result: ControlResult | None = None
        self.bound_families, self.row_families = self._families()
        self._soft_families = frozenset(f.name for f in self.row_families if f.soft)
        self._elastic_families = frozenset(f.name for f in self.row_families if f.elastic)

    def _families(self) -> tuple[list[BoundFamily], list[RowFamily]]:
        """The QP's constraint families, in the order they apply (bounds) and stack (rows)."""
        c = self.config
        bounds: list[BoundFamily] = [
            JointLimits(self.arm.lower, self.arm.upper, self.a_brake),
            ProbedJoints(),
            GentleJoints(c.unproven_acceleration, c.imprecise_acceleration),
        ]
        dampers = (c.damper_time, c.approach_brake, c.separation_speed, c.margin)
        rows: list[RowFamily] = [
            TorqueLimits(self._tau_max),
            DistanceMargins(*dampers, lookahead=c.margin_lookahead),
            SampledMargins(*dampers, lookahead=c.margin_lookahead),
        ]
        if c.setpoint == "leading" and c.servo_reach:
            rows.append(ServoReach(self._servos))
        return bounds, rows

    # --- public --------------------------------------------------------------------------------
    @classmethod
    def for_plant(cls, arm: Arm, plant: Any, **settings: Any) -> QPController:
        """A controller for `plant`: its control period, and for a plant of position servos
        (`plant.actuation` is `Actuation.SERVO`: DART's servo plant, the Dynamixel bus) the settings
        that go with them (the leading set-point, slower dampers); `settings` override either."""
        actuation = Actuation.parse(getattr(plant, "actuation", Actuation.TORQUE))
        base = SERVO_SETTINGS if actuation is Actuation.SERVO else {}
        return cls(arm, dt=plant.dt, **{**base, **settings})

    def declare_frozen(self, joints: Iterable[int]) -> None:
        """Tell the controller that these joints (numbered 1..7) are locked."""
        for j in joints:
            if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 1 <= j <= 7:
                raise ValueError(f"frozen joint must be 1..7, got {j!r}")
            self.declared_frozen[j - 1] = True
        if self.estimator is not None:
            self.estimator.declare_frozen(self.declared_frozen)

    def use_grasp_mode(self, disturbance_observer_hz: float) -> None:
        """Grasping: the gripper servo's own loop drives the jaws with its force (computed torque on
        the jaw's model never squeezes), and the joint-torque disturbance observer at this bandwidth (Hz)
        plans with the contact load the model does not explain."""
        if not (np.isfinite(disturbance_observer_hz) and disturbance_observer_hz > 0):
            raise ValueError(f"disturbance_observer_hz must be positive, got {disturbance_observer_hz!r}")
        self.config.gripper_servo = True
        self.config.disturbance_observer_hz = float(disturbance_observer_hz)

    def reset(self) -> None:
        """Forget the fault evidence and the warm start (a new episode); declared joints stay."""
        self.stall.reset()
        self._encoders.reset()
        self._blind_seen = 0.0
        if self.estimator is None:
            self.camera.reset()
        else:  # the estimator resets its camera
            self.estimator.reset()
            self.estimator.declare_frozen(self.declared_frozen)
        self._last_command = None
        self._planned_jaw_speed = None
        self._gripper.reset()
        self._observer = None
        self._brake_travel, self._since_brake = None, 0
        self.velocity_tracking.reset()
        self._setpoint = None
        self._servos_started = False
        self.hidden_response.reset()
        self.qp.warm_start = None
        self.last_result = None

    def command(
        self, measurement: Measurement, q_target: np.ndarray, frame: PoseFrame | None | TakeFrame = TAKE_FRAME
    ) -> Command:
        """The safe command for this inner step (see `solve` for the full result)."""
        return self.solve(measurement, q_target, frame).command

    def solve(
        self, measurement: Measurement, q_target: np.ndarray, frame: PoseFrame | None | TakeFrame = TAKE_FRAME
    ) -> ControlResult:
        """One inner step: assemble the QP from its constraint families, solve, fall back if need be.
        `frame` is the camera's frame at this measurement for the estimator (None: none this
        period); by default the estimator takes it with its own camera."""
        t0 = time.perf_counter()
        self._check_actuation(measurement)
        q_star = self.arm.check_q(q_target, "q_target")
        if not (np.isfinite(measurement.q).all() and np.isfinite(measurement.dq).all()):
            return self._bad_measurement()
        self._last_good_q = measurement.q.copy()
        self.velocity_tracking.observe(measurement.dq)
        plan = self._planning_model(measurement, frame)
        timings = {"estimator": time.perf_counter() - t0}
        problem = self._assemble(measurement, q_star, plan, timings)
        t = time.perf_counter()
        errors_before = self.qp.errors
        x, slack, status = self._solve_or_recover(problem)
        solver_error = self.qp.last_error if self.qp.errors > errors_before else None
        timings["solve"] = time.perf_counter() - t
        braking = x is None
        if x is None:  # the brake; a backend that raised is reported as such, not as infeasibility
            status = "brake" if solver_error is None else "solver_error"
        x = self._brake_or_release(problem, x)
        command = self._command(x, problem.state, q_star, braking)
        if problem.observer is not None:
            problem.observer.record(command.tau)
        v_next = measurement.dq + x * self.dt
        self._record_command(command, v_next, braking, measurement.q)
        self.velocity_tracking.planned(measurement.dq, v_next)
        self.last_result = self._result(
            command, x, braking, status, solver_error, problem, plan, slack, timings
        )
        return self.last_result

    def _check_actuation(self, measurement: Measurement) -> None:
        if measurement.actuation is not None and measurement.actuation is not self.actuation:
            raise ValueError(
                f"this controller is set up for {self.actuation} actuation, the measurement comes from a "
                f"{measurement.actuation} plant: make it with QPController.for_plant(arm, plant)"
            )

    def _assemble(
        self, measurement: Measurement, q_star: np.ndarray, plan: PlanningModel, timings: dict[str, float]
    ) -> StepProblem:
        """The step's state, then every constraint family's bounds and rows and the objective."""
        c, dq = self.config, measurement.dq
        t = time.perf_counter()
        M, h = self._dynamics(plan.q, dq)
        observer = self._disturbance_observer()
        if observer is not None:  # plan with what the model does not explain (a held object's load)
            h = h - observer.update(M, h, dq, plan.locked)
        timings["dynamics"], t = time.perf_counter() - t, time.perf_counter()
        rows = self.arm.distance_rows(plan.q, c.detection_distance + plan.reach)
        sampled = tuple(
            (self.arm.distance_rows(q_s, c.detection_distance + plan.reach), u_s)
            for q_s, u_s in plan.sampled_models(c.sampled_uncertainty)
        )
        timings["distances"], t = time.perf_counter() - t, time.perf_counter()
        margin, speed = self.hidden_response.update(plan.hidden, plan.residual)
        reference, start = self._servo_state(measurement.q)
        gain = self.velocity_tracking.gain
        state = StepState(
            q_measured=measurement.q,
            dq=dq,
            q_target=q_star,
            plan=plan,
            M=M,
            h=h,
            rows=rows,
            margin=margin,
            velocity_cap=self.velocity_tracking.cap(self._velocity_limit * speed),
            dt=self.dt,
            acceleration_gain=gain,
            servo_reference=reference,
            setpoint_start=start,
            sampled_rows=sampled,
        )
        bounds: Bounds | None = None
        for bound_family in self.bound_families:
            bounds = bound_family.compute(state, bounds)
        assert bounds is not None
        # the reference from the encoders (what the target is set in), not from the planning model
        q_ref = (
            reference_acceleration(measurement.q, dq, q_star, self.kp, self.kd, plan.locked & ~plan.probing)
            / gain
        )
        P, cost = tracking_objective(q_ref, c.regularization)
        problem = StepProblem(state, observer, P, cost, bounds)
        for family in self.row_families:
            problem.inequalities[family.name] = family.compute(state)
        problem.soft, problem.elastic = self._soft_families, self._elastic_families
        timings["build"] = time.perf_counter() - t
        return problem

    def _brake_or_release(self, problem: StepProblem, x: np.ndarray | None) -> np.ndarray:
        """The brake's acceleration when the QP gave none; after a solved step, count toward
        releasing the brake's hold. The hold's travel integrates the measured velocity either way."""
        dq = problem.state.dq
        if self._brake_travel is not None:
            self._brake_travel += dq * self.dt
        if x is not None:
            self._since_brake += 1
            if self._since_brake > self.config.brake_hold_steps:
                self._brake_travel = None
            return x
        return self._brake(problem, dq, problem.state.plan.locked)

    def _brake(self, problem: StepProblem, dq: np.ndarray, locked: np.ndarray) -> np.ndarray:
        """The brake QP, pulled back toward where the brake began; when the joint bounds cannot be
        met within the torque limits (a joint already past its planning speed), the same QP with
        those joints bounded only by their own speed limit (or their speed now, if faster), then
        every joint so, then under the torque limits alone (locked joints held); if even that
        fails, the clipped torques that stop the joints. Stopping one joint hard drives its
        neighbours in a coupled chain: a joint freed of every bound was sped past its limit by the
        brake itself; clipping each torque on its own turns the chain's accelerations arbitrarily,
        so it comes last."""
        if self._brake_travel is None:
            self._brake_travel = np.zeros_like(dq)
        self._since_brake = 0
        hold = self.config.brake_stiffness * self._brake_travel
        hard, b = problem.stacked(soft=False), problem.bounds
        x = brake_solve(self.qp, hard.G, hard.h, b.lb, b.ub, dq, locked, self.dt, hold)
        if x is None:
            # the joints past their planning speed bounded by their own speed limit (or their speed
            # now, if faster), then every joint so, then every joint free
            speed = np.maximum(self._speed_limit, np.abs(dq))
            own_lb, own_ub = (-speed - dq) / self.dt, (speed - dq) / self.dt
            own_lb[locked], own_ub[locked] = 0.0, 0.0
            fast = (np.abs(dq) > problem.state.velocity_cap) & ~locked
            if fast.any():
                lb, ub = np.where(fast, own_lb, b.lb), np.where(fast, own_ub, b.ub)
                x = brake_solve(self.qp, hard.G, hard.h, lb, ub, dq, locked, self.dt, hold)
            if x is None:
                x = brake_solve(self.qp, hard.G, hard.h, own_lb, own_ub, dq, locked, self.dt, hold)
        if x is None:
            free = np.where(locked, 0.0, np.inf)
            x = brake_solve(self.qp, hard.G, hard.h, -free, free, dq, locked, self.dt, hold)
        if x is None:
            s = problem.state
            x = brake_acceleration(s.M, s.h, dq, locked, self._tau_max, self.dt, hold)
        return x

    def _result(
        self,
        command: Command,
        x: np.ndarray,
        braking: bool,
        status: str,
        solver_error: str | None,
        problem: StepProblem,
        plan: PlanningModel,
        slack: np.ndarray,
        timings: dict[str, float],
    ) -> ControlResult:
        """The step's ControlResult: its command, status and which constraints bind."""
        rows, b = problem.state.rows, problem.bounds
        tau_max = self._tau_max

        def active() -> ActiveSets:
            margins = problem.stacked(soft=True)
            return active_sets(
                x,
                braking,
                b.lb,
                b.ub,
                b.v_lo,
                b.v_up,
                problem.state.velocity_cap,
                command.tau,
                tau_max,
                plan.locked,
                margins.pair_index,
                margins.G,
                margins.h,
                slack,
            )

        return ControlResult(
            command=command,
            qdd=x,
            fallback=braking,
            status=status,
            solver_error=solver_error,
            active=active,
            frozen=plan.locked,
            min_distance=float(rows.distance.min()) if len(rows.distance) else float("inf"),
            max_slack=float(slack.max()) if len(slack) else 0.0,
            residual=plan.residual,
            hidden_fault=plan.hidden,
            timings=timings,
            belief=self.belief,
        )

    def _bad_measurement(self) -> ControlResult:
        """Non-finite encoders or velocities: hold where the arm last was, learn nothing from it."""
        nv = self.arm.model.nv
        q = self._last_good_q if self._last_good_q is not None else np.zeros(nv)
        tau = np.clip(
            pin.computeGeneralizedGravity(self.arm.model, self.arm.data, q), -self._tau_max, self._tau_max
        )
        none = np.zeros(nv, dtype=bool)
        if self._servos_started:  # a position servo heads there at full speed (a moving speed of 0)
            n = len(self._servos.stiffness)
            self._servos.advance_reference(q[:n], np.zeros(n), self.dt)
        self.last_result = ControlResult(
            command=Command(q_des=q, dq_des=np.zeros(nv), tau=tau),
            qdd=np.zeros(nv),
            fallback=True,
            status="bad_measurement",
            active=ActiveSets(none, none, none.copy(), np.zeros(0, dtype=int)),
            frozen=self.declared_frozen.copy(),
            min_distance=float("inf"),
            max_slack=0.0,
            residual=0.0,
            hidden_fault=False,
            timings={},
            belief=self.belief,
        )
        return self.last_result

    # --- the pieces of a step ----------------------------------------------------------------------
    def _dynamics(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M(q) (symmetric) and h(q, q̇) with the URDF joint damping."""
        model, data = self.arm.model, self.arm.data
        M = pin.crba(model, data, q).copy()
        M[self._lower_triangle] = M.T[self._lower_triangle]  # CRBA fills the upper triangle only
        return M, pin.nonLinearEffects(model, data, q, dq) + self._damping * dq

    def _planning_model(self, measurement: Measurement, frame: PoseFrame | None | TakeFrame) -> PlanningModel:
        """The joint angles the QP plans with, which joints it locks, and how wrong that may be."""
        c, q = self.config, measurement.q
        if self.estimator is None:  # blind: the encoders as they read, stall detector, mismatch monitor
            locked = self.declared_frozen | (self.stall.observe(q) if c.stall_detection else False)
            residual = self._blind_residual(measurement, frame)
            return blind_model(q, locked, residual, c.mismatch_threshold)
        self.belief = self.estimator.update(measurement, self._last_command, frame=frame)
        return believed_model(
            q, self.belief, self.declared_frozen, c.stall_detection, self.estimator.probe_duration
        )

    def _blind_residual(self, measurement: Measurement, frame: PoseFrame | None | TakeFrame) -> float:
        """The mismatch monitor's residual: FK of the encoders at the last frame's capture against
        that frame, held between frames."""
        if measurement.ee_pose is None or not self.config.mismatch_monitor:
            return 0.0
        if not np.isfinite(measurement.ee_pose[0]).all():  # a camera that cannot see is no evidence of health
            return max(self.config.hidden_fault_margin, 2 * self.config.mismatch_threshold)
        self._encoders.record(measurement.t, measurement.q)
        if isinstance(frame, TakeFrame):
            frame = self.camera.observe(measurement)
        q_then = None if frame is None else self._encoders.at(frame.t)
        if frame is not None and q_then is not None:
            self._blind_seen = self.monitor.residual(q_then, frame.position)
        return self._blind_seen

    def _record_command(self, command: Command, v_next: np.ndarray, braking: bool, q: np.ndarray) -> None:
        # the estimator weighs what the QP planned (v⁺, and where it puts the joints one period on):
        # under the brake that is the decelerating velocity, though a position servo is told to
        # stop; a servo plant's q_des leads and its dq_des is the moving-speed cap, not the plan
        planned = (
            command.q_des if self.config.setpoint == "one_step" else (q if braking else q + v_next * self.dt)
        )
        self._last_command = Command.unchecked(planned, v_next, command.tau)
        if self.estimator is None and self.config.stall_detection:
            self.stall.commanded(v_next)

    def _solve_or_recover(self, problem: StepProblem) -> tuple[np.ndarray | None, np.ndarray, str]:
        """The hard QP; if infeasible, every row but the elastic ones held and those violated least;
        if that fails, the recovery QP (soft rows violated least, elastic ones dropped); (q̈ or None,
        slack per soft row, status)."""
        p, b = problem, problem.bounds
        every = p.stacked()
        x = self.qp.solve(p.P, p.cost, every.G, every.h, b.lb, b.ub)
        soft = p.stacked(soft=True)
        slack, status = np.zeros(len(soft.h)), "ok"
        weight = self.config.recovery_tracking_weight
        elastic = p.stacked(elastic=True) if x is None and p.elastic else None
        if elastic is not None and len(elastic.h):
            held = p.stacked(elastic=False)
            stretched = recovery_solve(
                self.qp, p.P, p.cost, held.G, held.h, elastic.G, elastic.h, b.lb, b.ub, weight
            )
            if stretched is not None:
                x, status = stretched[0], "stretched"
        if x is None and len(soft.h):
            hard = p.stacked(soft=False)
            recovered = recovery_solve(
                self.qp, p.P, p.cost, hard.G, hard.h, soft.G, soft.h, b.lb, b.ub, weight
            )
            if recovered is not None and recovered[1].max() <= self.config.recovery_slack_limit:
                (x, slack), status = recovered, "recovery"
        self.qp.warm_start = x if status == "ok" else None
        return x, slack, status

    def _command(self, x: np.ndarray, state: StepState, q_star: np.ndarray, braking: bool) -> Command:
        """The plant's command for the acceleration x: torque, set-points and the goal they head to."""
        M, h, q, dq, velocity_cap = state.M, state.h, state.q_measured, state.dq, state.velocity_cap
        # A locked joint's row is the torque that holds it still: ignored by a really locked joint,
        # and it keeps a wrongly suspected one from dropping under gravity.
        tau = M @ x + h
        c = self.config
        g = GRIPPER
        if self._planned_jaw_speed is not None:
            # The light jaw feels every error of the arm's model; half a deadbeat correction of the
            # speed error it shows keeps it near the speed it was planned to have.
            tau[g] += JAW_FEEDBACK * M[g, g] / self.dt * (self._planned_jaw_speed - dq[g])
        self._planned_jaw_speed = dq[g] + x[g] * self.dt
        tau = clamp(tau, -self._tau_max, self._tau_max)
        if c.gripper_servo:
            # the gripper servo's own loop (blocked by an object it squeezes, which computed torque
            # on the jaw's model never does), on a goal profiled at the jaw's speed: an unprofiled goal
            # slams the jaw at full force, and the reaction at the wrist outweighs joint 7's limit
            tau[g] = self._gripper.force(q[g], dq[g], q_star[g], self.dt, c.gripper_force)
        else:
            self._gripper.reset()
        v_next = dq + x * self.dt
        goal = clamp(q_star, self._lower, self._upper)  # where these set-points are heading
        if c.setpoint == "leading":  # position servos: the set-point leads, the speed register caps
            feedforward = (
                tau if c.setpoint_feedforward == "planned" else clamp(h, -self._tau_max, self._tau_max)
            )
            command = Command(
                q_des=self._leading_setpoint(q, v_next, feedforward, braking),
                dq_des=velocity_cap.copy(),
                tau=tau,
                goal=goal,
            )
            n = len(self._servos.stiffness)
            self._servos.advance_reference(command.q_des[:n], command.dq_des[:n], self.dt)
            return command
        if braking:
            return Command(q_des=q, dq_des=np.zeros_like(q), tau=tau, goal=goal)
        return Command(q_des=q + v_next * self.dt, dq_des=v_next, tau=tau, goal=goal)

    def _disturbance_observer(self) -> DisturbanceObserver | None:
        """The observer while `disturbance_observer_hz` > 0 (it may be switched on mid-episode)."""
        hz = self.config.disturbance_observer_hz
        if hz <= 0:
            self._observer = None
        elif self._observer is None or self._observer.bandwidth_hz != hz:
            observed = np.ones(self.arm.model.nv, dtype=bool)
            observed[GRIPPER] = False  # the jaw's load is the gripper servo's business
            self._observer = DisturbanceObserver(self.arm.model.nv, self.dt, hz, observed, self._tau_max)
        return self._observer

    def _servo_state(self, q: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """On a position-servo plant: each servo's reference (torque on at rest: where its encoder
        reads) and where the leading set-point's integration starts; None, None otherwise."""
        if self.config.setpoint != "leading":
            return None, None
        n = len(self._servos.stiffness)
        if not self._servos_started:
            self._servos.reset(q[:n])
            self._servos_started = True
        lead = self.config.setpoint_lead
        start = q if self._setpoint is None else q + clamp(self._setpoint - q, -lead, lead)
        return self._servos.reference.copy(), start[:n]

    def _leading_setpoint(
        self, q: np.ndarray, v_next: np.ndarray, tau: np.ndarray, braking: bool
    ) -> np.ndarray:
        """What a position servo must be told to do what the QP planned: the integrated safe
        reference r ← r + v⁺·dt (within ±lead of the encoders; restarted at q under the brake), plus
        the error its loop needs to produce the torque τ at the planned speed, (τ + b·v⁺)/k, from the
        servo model's stiffness k and back-EMF damping b; τ is the planned torque or its static part
        h(q, q̇) (`setpoint_feedforward`). One period ahead (q + v⁺·dt) the servo would barely move;
        an unclamped integral would keep it going after the plan stops."""
        lead = self.config.setpoint_lead
        start = q if (self._setpoint is None or braking) else self._setpoint
        self._setpoint = q + clamp(start + v_next * self.dt - q, -lead, lead)
        n = len(self._servos.stiffness)
        setpoint = self._setpoint.copy()
        setpoint[:n] += (tau[:n] + self._servos.damping * v_next[:n]) / self._servos.stiffness
        return setpoint
