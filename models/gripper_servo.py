"""The gripper's position servo: what it does with a goal opening (m).

    r ← r + clip(goal − r, ±speed·dt)            its goal, profiled at the jaw's no-load speed
    F = clip(k·(r − q) − b·(q̇ − ṙ), ±F_max)      a P-D law toward it, the force capped

In free motion the jaw follows the profile with little force; blocked by an object, the profile runs
on and the loop squeezes with up to F_max. The DART servo plant drives the jaw with it, and the QP
controller computes the gripper's force with it while grasping (`QPConfig.gripper_servo`).
"""

from __future__ import annotations

import math


class GripperServo:
    """`force(q, dq, goal, dt)` once per step; `reset()` when the jaw is taken over anew."""

    def __init__(
        self, speed: float, gain: float = 2000.0, damping: float = 20.0, max_force: float = 20.0
    ) -> None:
        for name, value in (("speed", speed), ("gain", gain), ("damping", damping), ("max_force", max_force)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"gripper servo {name} must be finite and > 0, got {value!r}")
        self.speed, self.gain, self.damping, self.max_force = (
            float(speed),
            float(gain),
            float(damping),
            float(max_force),
        )
        self.reference: float | None = None

    def reset(self) -> None:
        self.reference = None

    def force(self, q: float, dq: float, goal: float, dt: float, max_force: float | None = None) -> float:
        """The jaw's force (N) this step; `max_force` lowers the cap (a grasp's squeeze)."""
        r = q if self.reference is None else self.reference
        step = self.speed * dt
        self.reference = r + min(max(goal - r, -step), step)
        profile_speed = (self.reference - r) / dt
        f = self.gain * (self.reference - q) - self.damping * (dq - profile_speed)
        cap = self.max_force if max_force is None else min(max_force, self.max_force)
        return min(max(f, -cap), cap)
