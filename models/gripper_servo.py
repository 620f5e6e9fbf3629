"""The gripper's position servo: what it does with a goal opening (m).

    ṙ ← toward ±min(speed, √(2·a·|goal − r|)) by ≤ a·dt    its goal, profiled: the jaw's speed limit,
    r ← r + ṙ·dt (never past the goal)                        accelerating and stopping at a
    F = clip(k·(r − q) − b·(q̇ − ṙ), ±F_max)                  a P-D law toward it, the force capped,
                                                              only braking at the speed limit

In free motion the jaw follows the profile with little force; blocked by an object, the profile runs
on and the loop squeezes with up to F_max. The profile's acceleration is within what the squeeze
gives the jaw with its servo's rotor (0.46 kg reflected onto the jaw's travel,
`servo_models.joint_armature`): a profile that starts at full speed leaves a capped loop behind, and
catching up overshoots the jaw's speed limit. The DART servo plant drives the jaw with it, and the
QP controller computes the gripper's force with it while grasping (`QPConfig.gripper_servo`).
"""

from __future__ import annotations

import math

# The loop for the jaw with its rotor (0.47 kg): 65 rad/s, damped at 0.8 of critical.
GAIN = 2000.0  # N/m
DAMPING = 50.0  # N·s/m
ACCELERATION = 5.0  # m/s²: half what the grasp's 5 N squeeze gives the jaw and its rotor


class GripperServo:
    """`force(q, dq, goal, dt)` once per step; `reset()` when the jaw is taken over anew."""

    def __init__(
        self,
        speed: float,
        gain: float = GAIN,
        damping: float = DAMPING,
        max_force: float = 20.0,
        acceleration: float = ACCELERATION,
    ) -> None:
        for name, value in (
            ("speed", speed),
            ("gain", gain),
            ("damping", damping),
            ("max_force", max_force),
            ("acceleration", acceleration),
        ):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"gripper servo {name} must be finite and > 0, got {value!r}")
        self.speed, self.gain, self.damping, self.max_force = (
            float(speed),
            float(gain),
            float(damping),
            float(max_force),
        )
        self.acceleration = float(acceleration)
        self.reference: float | None = None
        self.rate = 0.0

    def reset(self) -> None:
        self.reference = None
        self.rate = 0.0

    def force(self, q: float, dq: float, goal: float, dt: float, max_force: float | None = None) -> float:
        """The jaw's force (N) this step; `max_force` lowers the cap (a grasp's squeeze)."""
        r = q if self.reference is None else self.reference
        ahead = goal - r
        wanted = math.copysign(min(self.speed, math.sqrt(2.0 * self.acceleration * abs(ahead))), ahead)
        change = self.acceleration * dt
        self.rate = min(max(wanted, self.rate - change), self.rate + change)
        step = self.rate * dt
        if abs(step) >= abs(ahead) and step * ahead >= 0:  # arrives this step
            step, self.rate = ahead, 0.0
        self.reference = r + step
        f = self.gain * (self.reference - q) - self.damping * (dq - self.rate)
        if dq >= self.speed:  # at its speed limit the loop only brakes (catching up on a lag would
            f = min(f, self.damping * (self.speed - dq))  # overshoot it)
        elif dq <= -self.speed:
            f = max(f, self.damping * (-self.speed - dq))
        cap = self.max_force if max_force is None else min(max_force, self.max_force)
        return min(max(f, -cap), cap)
