"""What a Dynamixel servo does with a goal position: its model's physics and position loop.

One table per servo model (ROBOTIS e-manual figures at 12 V), used by the DART servo plant and by
the hardware driver (which adds the control-table addresses). The loop, per servo, each physics step:

    r ← r + clip(goal − r, ±moving_speed·dt)                   the servo's own speed-limited reference
    e = r − encoder angle, in ticks
    MX-106 (PID, register units):  duty = (P/8·e + I·1000/2048·Σe·dt − D·4/1000·ė) / DUTY_FULL_SCALE
    AX-12A (compliance):           duty = sign(e)·(punch + (1 − punch)·min(1, (|e| − margin)/slope)),
                                   0 inside the margin
    τ = τ_stall · (clip(duty, ±torque_limit) − ω/ω_no_load)     a DC motor's torque–speed line, so the joint
                                                                 stalls at τ_stall and runs out at ω_no_load
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bpm_control.models.linalg import clamp

DUTY_FULL_SCALE = 1023.0  # the PWM register's full scale (protocol 1.0)


@dataclass(frozen=True)
class ServoPhysics:
    name: str
    ticks: int  # position resolution: 0 .. ticks-1
    span_deg: float  # angle covered by 0 .. ticks-1
    center_tick: int  # the tick at joint zero before calibration
    speed_rad_s_per_unit: float  # moving-speed register unit
    stall_torque: float  # N·m
    no_load_speed: float  # rad/s
    loop: str  # "pid" or "compliance"
    gear_ratio: float  # motor turns per output turn (ROBOTIS e-manual)
    rotor_inertia: float  # kg·m², the motor's rotor (an estimate: see ARMATURE_SOURCES)
    # default loop registers
    p_gain: int = 32
    i_gain: int = 0
    d_gain: int = 0
    margin: int = 1  # compliance margin, ticks
    slope: int = 32  # compliance slope, ticks
    punch: int = 32  # minimum duty outside the margin, in DUTY_FULL_SCALE units

    @property
    def rad_per_tick(self) -> float:
        return math.radians(self.span_deg / (self.ticks - 1))

    @property
    def armature(self) -> float:
        """kg·m²: the rotor's inertia reflected through the gearbox, N²·J_rotor, which the joint
        carries on top of its link's inertia (the gear train's own inertia is neglected)."""
        return self.gear_ratio**2 * self.rotor_inertia


def _rpm(rpm: float) -> float:
    """rad/s"""
    return rpm * 2 * math.pi / 60.0


# Rotor inertias are estimates (ROBOTIS publishes the gear ratio, not the rotor): the MX-106's
# coreless Maxon motor taken as a 17 mm coreless rotor's ≈ 0.9 g·cm², the AX-12A's cored motor as a
# 20 mm class cored rotor's ≈ 0.4 g·cm². Reflected through 225:1 and 254:1 they dwarf the wrist
# links' own ≈ 2e-4 kg·m²; each motor's mechanical time constant J·ω_no_load/τ_stall comes out at a
# few milliseconds (MX-106) to ten (AX-12A with its link), as small geared servos have.
ARMATURE_SOURCES = {
    "gear_ratio": "ROBOTIS e-manual: MX-106 225:1, AX-12A 254:1",
    "rotor_inertia": "estimates: 17 mm coreless (MX-106) 0.9 g·cm², 20 mm cored (AX-12A) 0.4 g·cm²",
    "jaw_lever": "estimate: the gripper AX-12A's stall torque over the jaw's force limit (jaw_lever)",
}
AX12A = ServoPhysics("AX-12A", 1024, 300.0, 512, _rpm(0.111), 1.5, _rpm(59), "compliance", 254.0, 0.4e-7)
MX106 = ServoPhysics("MX-106", 4096, 360.0, 2048, _rpm(0.114), 8.4, _rpm(45), "pid", 225.0, 0.9e-7)
MX106_P2 = ServoPhysics(
    "MX-106(2.0)", 4096, 360.0, 2048, _rpm(0.229), 8.4, _rpm(45), "pid", 225.0, 0.9e-7, p_gain=850
)
PHYSICS: dict[str, ServoPhysics] = {m.name: m for m in (AX12A, MX106, MX106_P2)}

# The paper's arm, joints 1..7 (the gripper's AX-12A drives the jaw through its own linkage)
ARM_SERVOS: tuple[str, ...] = ("MX-106", "MX-106", "MX-106", "AX-12A", "AX-12A", "AX-12A", "AX-12A")
GRIPPER_SERVO = "AX-12A"


@dataclass
class ServoDrive:
    """One physics step's drive of each joint, split for a stable integrator: a spring of stiffness
    `stiffness` toward `rest` (encoder frame) and a damper `damping` (both integrated implicitly by
    the simulator), plus a bounded explicit torque `torque` (punch, saturation, integral term)."""

    stiffness: np.ndarray
    rest: np.ndarray
    damping: np.ndarray
    torque: np.ndarray

    def total(self, encoder: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """The torque the drive applies at this state (what an explicit step would use)."""
        return self.stiffness * (self.rest - encoder) - self.damping * velocity + self.torque


class ServoBank:
    """The position loops of a row of servos (one per joint), stepped at the physics rate."""

    def __init__(self, models: tuple[str, ...] = ARM_SERVOS, torque_limit: float = 1.0) -> None:
        unknown = [m for m in models if m not in PHYSICS]
        if unknown:
            raise ValueError(f"unknown servo model {unknown[0]!r}; expected one of {', '.join(PHYSICS)}")
        if not 0 < torque_limit <= 1:
            raise ValueError(f"torque_limit must be in (0, 1], got {torque_limit}")
        self.models = tuple(PHYSICS[m] for m in models)
        n = len(models)
        col = lambda f: np.array([f(m) for m in self.models], dtype=float)  # noqa: E731
        self.stall_torque = col(lambda m: m.stall_torque)
        self.no_load_speed = col(lambda m: m.no_load_speed)
        self.rad_per_tick = col(lambda m: m.rad_per_tick)
        self.pid = np.array([m.loop == "pid" for m in self.models])
        self.kp = col(lambda m: m.p_gain / 8.0)
        self.ki = col(lambda m: m.i_gain * 1000.0 / 2048.0)
        self.kd = col(lambda m: m.d_gain * 4.0 / 1000.0)
        self.margin, self.slope = col(lambda m: m.margin), col(lambda m: m.slope)
        self.punch = col(lambda m: m.punch / DUTY_FULL_SCALE)
        self.min_speed = col(lambda m: m.speed_rad_s_per_unit)
        self.torque_limit = torque_limit
        self.per_tick = self.stall_torque / (
            DUTY_FULL_SCALE * self.rad_per_tick
        )  # N·m/rad per duty unit per tick
        # each loop's stiffness in its linear region and its back-EMF (+ D) damping: constants
        self.stiffness = np.where(
            self.pid, self.per_tick * self.kp, self.per_tick * DUTY_FULL_SCALE * (1 - self.punch) / self.slope
        )
        self.damping = self.stall_torque / self.no_load_speed + np.where(
            self.pid, self.per_tick * self.kd, 0.0
        )
        self.reference = np.zeros(n)
        self.integral = np.zeros(n)

    @property
    def torque_rise_time(self) -> np.ndarray:
        """s per servo: how long its reference, ramping at the no-load speed from the encoder's
        angle, takes to raise the loop's torque from zero to stall (τ_stall / (k·ω_no_load))."""
        return self.stall_torque / (self.stiffness * self.no_load_speed)

    def reset(self, encoder: np.ndarray) -> None:
        """Torque on at rest: each servo's reference is where its encoder reads."""
        self.reference = np.asarray(encoder, float).copy()
        self.integral[:] = 0.0

    def ramp_speed(self, moving_speed: np.ndarray | None) -> np.ndarray:
        """rad/s: how fast each servo's own reference moves for this moving-speed command (None or
        0: the motor's no-load speed; else within the register's least unit and the no-load speed)."""
        if moving_speed is None:
            return self.no_load_speed
        return np.where(
            np.abs(moving_speed) > 0,
            clamp(np.abs(moving_speed), self.min_speed, self.no_load_speed),
            self.no_load_speed,
        )

    def advance_reference(self, goal: np.ndarray, moving_speed: np.ndarray | None, dt: float) -> None:
        """Each servo's own reference moves toward `goal` by at most its ramp speed × `dt`."""
        step = self.ramp_speed(moving_speed) * dt
        self.reference = self.reference + clamp(goal - self.reference, -step, step)

    def drive(
        self, goal: np.ndarray, moving_speed: np.ndarray | None, encoder: np.ndarray, dt: float
    ) -> ServoDrive:
        """Advance each servo's reference toward `goal` by one physics step of `dt` and return its
        drive (goal, encoder in rad; moving speed in rad/s, None or 0: as fast as the motor goes)."""
        self.advance_reference(goal, moving_speed, dt)
        e = (self.reference - encoder) / self.rad_per_tick  # ticks
        ts, limit = self.stall_torque, self.torque_limit
        # MX: PID in register units (the integral is explicit and bounded)
        self.integral = np.where(
            self.pid, clamp(self.integral + e * dt, -DUTY_FULL_SCALE, DUTY_FULL_SCALE), 0.0
        )
        i_duty = self.ki * self.integral / DUTY_FULL_SCALE
        pid_duty = self.kp * e / DUTY_FULL_SCALE + i_duty
        pid_linear = np.abs(pid_duty) < limit
        # AX: compliance margin, punch and slope
        outside = np.abs(e) - self.margin
        ax_linear = (outside > 0) & (self.punch + (1 - self.punch) * outside / self.slope < limit)
        ax_saturated = (outside > 0) & ~ax_linear
        sign = np.sign(e)
        stiffness = np.where(np.where(self.pid, pid_linear, ax_linear), self.stiffness, 0.0)
        rest = np.where(self.pid, self.reference, self.reference - sign * self.margin * self.rad_per_tick)
        torque = np.where(
            self.pid,
            np.where(pid_linear, ts * i_duty, ts * limit * np.sign(pid_duty)),
            np.where(ax_linear, sign * ts * self.punch, np.where(ax_saturated, sign * ts * limit, 0.0)),
        )
        return ServoDrive(stiffness, rest, self.damping, torque)


def jaw_lever(jaw_force_limit: float, model: str = GRIPPER_SERVO) -> float:
    """m/rad: the gripper linkage's jaw travel per radian of its servo's output. The jaw's force
    limit is its servo's stall torque through the linkage, as each arm joint's torque limit is its
    servo's own (an estimate: the linkage is not published; 20 N on an AX-12A gives 75 mm/rad, a
    7.5 cm lever, the 35 mm stroke in 27° of the servo, no-load 0.46 m/s)."""
    if not (math.isfinite(jaw_force_limit) and jaw_force_limit > 0):
        raise ValueError(f"jaw_force_limit must be finite and > 0, got {jaw_force_limit!r}")
    return PHYSICS[model].stall_torque / jaw_force_limit


def joint_armature(
    models: tuple[str, ...] = ARM_SERVOS, nq: int = 8, jaw_force_limit: float | None = None
) -> np.ndarray:
    """kg·m² (kg for the jaw) per joint (nq entries): each arm joint's servo's reflected rotor
    inertia, and with `jaw_force_limit` (N) the gripper servo's reflected onto the jaw's travel,
    N²·J_rotor / lever² (none without it)."""
    unknown = [m for m in models if m not in PHYSICS]
    if unknown:
        raise ValueError(f"unknown servo model {unknown[0]!r}; expected one of {', '.join(PHYSICS)}")
    out = np.zeros(nq)
    out[: len(models)] = [PHYSICS[m].armature for m in models]
    if jaw_force_limit is not None:
        out[len(models)] = PHYSICS[GRIPPER_SERVO].armature / jaw_lever(jaw_force_limit) ** 2
    return out


def servo_loop_constants(models: tuple[str, ...] = ARM_SERVOS) -> tuple[np.ndarray, np.ndarray]:
    """(stiffness k in N·m/rad, damping b in N·m·s/rad) of each servo's loop in its linear region:
    a servo holding speed v against a load τ sits (τ + b·v)/k behind its goal."""
    bank = ServoBank(models)
    return bank.stiffness.copy(), bank.damping.copy()
