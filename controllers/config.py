"""The QP safety layer's knobs in one place, grouped by what they tune."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from bpm_control.models import gripper_servo as gripper_servo_loop
from bpm_control.models.servo_models import ARM_SERVOS, ServoBank


@dataclass
class QPConfig:
    """Every setting of QPController; a field may be passed as a keyword to QPController too.

    Grouped by what it tunes: tracking, limits, margins, the estimator's and monitor's faults, the
    fallback, the gripper, and the output stage for position servos. Each field's docstring says
    what it does and its unit."""

    # --- tracking -------------------------------------------------------------------------------
    kp: float | np.ndarray = 2500.0
    """1/s²: the PD reference's stiffness, q̈_ref = Kp (q* − q) − Kd q̇ (scalar or per joint)."""
    kd: float | np.ndarray | None = None
    """1/s: the PD reference's damping; None: critically damped, 2·√Kp."""
    regularization: float = 1e-4
    """½·reg·‖q̈‖² added to the objective: keeps the Hessian well conditioned (dimensionless)."""

    # --- limits ---------------------------------------------------------------------------------
    speed_scale: float = 0.6
    """Fraction of each joint's velocity limit the QP may use."""
    torque_scale: float = 0.95
    """Fraction of each actuator's stall torque the QP may use."""
    a_brake: float | np.ndarray = 10.0
    """rad/s²: the deceleration a joint keeps in reserve before a position limit."""

    tracking_feedback: bool = True
    """Torque plants: divide each joint's planned change of speed by the gain it showed, and keep the
    velocity-tracking error it showed over the last periods below its limit (velocity_tracking.py).
    A joint measured above its own speed limit is braked either way."""
    tracking_window: int = 20
    """Control periods the velocity-tracking error and an overspeed are remembered."""
    tracking_gain_floor: float = 1.5
    """Measured acceleration gains below this count as 1 (dimensionless, ≥ 1)."""

    # --- self / table margins (velocity dampers on coal distances) --------------------------------
    margin: float = 0.01
    """m: the base distance every checked pair keeps (widened by the model's uncertainty)."""
    detection_distance: float = 0.25
    """m: pairs farther apart give no row (far enough to brake from full speed)."""
    damper_time: float = 0.05
    """s: the damper's horizon; the margin is approached at most exponentially with it."""
    approach_brake: float = 10.0
    """m/s²: deceleration in reserve for an approaching pair (its braking-distance cap)."""
    separation_speed: float = 0.02
    """m/s: the most a pair closer than `margin` is asked to separate at, where the model's doubt
    widened its margin (there its motion can miss the plan: a wrong fit's gravity sags the jaw onto
    the table); with a sure model the dampers' millimetre of slack is left alone (margins.py)."""
    sampled_uncertainty: float = 0.2
    """rad: a stale imprecise joint this uncertain or more gets the margins' rows at both ends of
    its interval too, not only at the model's angle (elastic rows; inf: never)."""
    margin_lookahead: float = 0.0
    """s: the dampers bound the approach speed this long after the next period, q̇ + q̈·(dt + this),
    not at the period's end: a position servo changes its torque only as fast as its reference
    ramps, so an approach it is still accelerating cannot be stopped within one period (0: a torque
    plant, which can)."""

    # --- faults the controller can see -----------------------------------------------------------
    stall_detection: bool = True
    """Lock joints the stall evidence (or the blind stall detector) calls frozen."""
    unproven_acceleration: float = 40.0
    """rad/s²: a joint that has not yet followed a command since the reset accelerates at most this
    much (a joint frozen unannounced then shakes the rest of the arm little before it is locked)."""
    imprecise_acceleration: float = 300.0
    """rad/s²: every joint's acceleration cap while an imprecise joint is believed."""
    mismatch_monitor: bool = True
    """Blind layer only: compare FK of the encoders with the observed hand."""
    mismatch_threshold: float = 0.01
    """m between FK(q) and the observed hand above which a hidden fault is flagged."""
    hidden_fault_margin: float = 0.02
    """m: the most a hidden fault widens the margin."""
    hidden_fault_speed_scale: float = 0.5
    """Speed factor under a hidden fault."""
    hidden_fault_ramp: float = 0.2
    """s over which the hidden-fault response comes in (a step would jerk the arm)."""
    hidden_fault_hold: float = 2.0
    """s: decay time of the residual's peak."""

    # --- fallback -------------------------------------------------------------------------------
    recovery_tracking_weight: float = 1e-6
    """Tracking weight in the recovery QP (margins first, dimensionless)."""
    brake_stiffness: float = 400.0
    """1/s²: the brake's pull toward where it began (0: it only damps velocity). 400 is critical
    damping with the brake's velocity gain 1/(5·dt) at dt = 5 ms."""
    brake_hold_steps: int = 20
    """Control steps the brake's hold point stays after the last brake (brakes and solved steps
    alternate on a wrong fit)."""
    recovery_slack_limit: float = 0.05
    """m/s: a recovery that still approaches some pair this much faster than its damper allows is
    not taken: the brake slows every point of the arm at once, which no set of pairs can conflict
    with."""

    # --- gripper --------------------------------------------------------------------------------
    gripper_speed_scale: float = 0.3
    """Fraction of the jaw's speed limit the QP plans with: the light jaw feels every error in the
    arm's model (an imprecise draw, an unannounced freeze) and needs the headroom."""
    gripper_servo: bool = False
    """Drive the jaws with the gripper servo's own loop, squeezing with its force limit, instead of
    computed torque (the grasp mode)."""
    gripper_gain: float = gripper_servo_loop.GAIN
    """N/m: the gripper servo's stiffness."""
    gripper_damping: float = gripper_servo_loop.DAMPING
    """N·s/m: the gripper servo's damping."""
    gripper_force: float = 5.0
    """N: the squeeze (the servo's torque-limit register while grasping)."""
    disturbance_observer_hz: float = 0.0
    """Hz: bandwidth of the joint-torque disturbance observer (disturbance.py); 0: off. Holding an
    object, the light wrist needs it: computed torque alone makes it as stiff as its inertia."""

    # --- output stage for position servos ---------------------------------------------------------
    setpoint: str = "one_step"
    """What q_des a plant gets: "one_step" (q + v⁺·dt, for torque plants, where it is only a record)
    or "leading" (position-servo plants: the QP's velocities integrated from the last set-point, kept
    within `setpoint_lead` of the encoders, so the servo sees an error it moves for)."""
    setpoint_lead: float = 0.05
    """rad: how far a leading set-point may run ahead of the encoders."""
    setpoint_feedforward: str = "planned"
    """The torque a leading set-point feeds through the servo's loop: "planned" (M q̈ + h) or
    "static" (h: gravity, Coriolis, damping; the inertial part left to the servo's own loop)."""
    servo_reach: bool = True
    """Position servos: plan only torques each servo's own speed-limited reference can deliver this
    period (its goal within r ± s·dt; servo_reach.py)."""
    servo_models: tuple[str, ...] = ARM_SERVOS
    """Joints 1..7's servo models (their loop constants shape the set-point)."""

    def check(self, dt: float) -> None:
        """One clear error for a setting that cannot work."""
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be > 0, got {dt}")
        for name in ("kp", "a_brake") + (("kd",) if self.kd is not None else ()):
            values = np.asarray(getattr(self, name), float)
            if not (np.isfinite(values).all() and (values > 0).all()):
                raise ValueError(f"QP setting {name} must be finite and > 0, got {getattr(self, name)!r}")
        for name in ("speed_scale", "torque_scale", "gripper_speed_scale", "hidden_fault_speed_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 < value <= 1):
                raise ValueError(f"QP setting {name} must be in (0, 1], got {value!r}")
        for name in (
            "margin",
            "regularization",
            "hidden_fault_margin",
            "recovery_slack_limit",
            "brake_stiffness",
            "brake_hold_steps",
            "unproven_acceleration",
            "imprecise_acceleration",
            "approach_brake",
            "separation_speed",
            "margin_lookahead",
            "detection_distance",
            "gripper_force",
            "disturbance_observer_hz",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"QP setting {name} must be finite and ≥ 0, got {value!r}")
        if self.setpoint not in ("one_step", "leading"):
            raise ValueError(f"QP setting setpoint must be 'one_step' or 'leading', got {self.setpoint!r}")
        if self.setpoint_feedforward not in ("planned", "static"):
            raise ValueError(
                "QP setting setpoint_feedforward must be 'planned' or 'static', "
                f"got {self.setpoint_feedforward!r}"
            )
        if not (math.isfinite(self.setpoint_lead) and self.setpoint_lead > 0):
            raise ValueError(f"QP setting setpoint_lead must be finite and > 0, got {self.setpoint_lead!r}")
        if not (math.isfinite(self.tracking_gain_floor) and self.tracking_gain_floor >= 1):
            # a floor below 1 would let a gain near 0 (a joint that did not follow) divide the bounds
            raise ValueError(
                f"QP setting tracking_gain_floor must be finite and ≥ 1, got {self.tracking_gain_floor!r}"
            )
        if isinstance(self.tracking_window, bool) or not (
            isinstance(self.tracking_window, (int, np.integer)) and self.tracking_window >= 1
        ):
            raise ValueError(
                f"QP setting tracking_window must be an integer ≥ 1, got {self.tracking_window!r}"
            )
        if self.damper_time <= dt:
            raise ValueError(f"damper_time={self.damper_time} must exceed dt={dt} for the margin to hold")

    @classmethod
    def with_overrides(cls, base: QPConfig | None, overrides: dict) -> QPConfig:
        """`base` (or the defaults) with the named fields replaced; an unknown name is refused."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ValueError(
                f"unknown QPController setting {unknown[0]!r}; known: {', '.join(sorted(names))}"
            )
        values = {f.name: getattr(base, f.name) for f in fields(cls)} if base is not None else {}
        return cls(**{**values, **overrides})


def per_joint(value: float | np.ndarray, n: int, name: str) -> np.ndarray:
    """A scalar or per-joint setting as an (n,) array."""
    arr = np.broadcast_to(np.asarray(value, float), (n,)).copy()
    if not all(math.isfinite(v) for v in arr):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


# What a position-servo plant needs from the QP layer (ReachEnv, the demo and the safety runs take
# it from here): the leading set-point; a damper horizon longer than the servos' lag — an MX-106
# holding speed v sits b·v/k ≈ 0.08 s·v behind its goal, so approaches are slowed over 0.15 s
# instead of 0.05 s; and the dampers' lookahead, the time the fastest of the arm's servos (the
# wrist's AX-12A, whose light links most near pairs involve) takes to raise its torque to stall.
SERVO_SETTINGS: dict = {
    "setpoint": "leading",
    "damper_time": 0.15,
    "margin_lookahead": float(ServoBank(ARM_SERVOS).torque_rise_time.min()),
}
