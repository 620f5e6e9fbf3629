"""The camera that observes the hand: frames at its own rate, with optional Gaussian noise.

The plant's Measurement carries the true hand pose every control period; a Camera turns that into
what a real camera gives — a frame every `period` seconds (default the policy rate, 20 Hz), its
position and orientation perturbed by noise (seeded). One camera feeds every consumer: the env takes
each frame once and hands the same frame to the fault estimator and to the policy's observation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from bpm_control.models.plant import DEFAULT_COMMAND_PERIOD, Measurement
from bpm_control.models.rotations import quaternion_xyzw

TIME_TOLERANCE = 1e-9


@dataclass(frozen=True)
class PoseFrame:
    """One camera frame: time, hand position (m), rotation matrix and the same rotation as a unit
    quaternion (x, y, z, w) on the measured quaternion's side of the double cover."""

    t: float
    position: np.ndarray
    rotation: np.ndarray
    quaternion: np.ndarray


class Camera:
    """Frames of the observed hand pose at `period` s with noise std `position_noise` (m) and
    `orientation_noise` (rad, a random rotation vector)."""

    def __init__(
        self,
        period: float = DEFAULT_COMMAND_PERIOD,
        position_noise: float = 0.0,
        orientation_noise: float = 0.0,
        seed: int = 0,
    ) -> None:
        for name, value in (
            ("period", period),
            ("position_noise", position_noise),
            ("orientation_noise", orientation_noise),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"camera {name} must be a finite number ≥ 0, got {value!r}")
        self.period = float(period)
        self.position_noise, self.orientation_noise = float(position_noise), float(orientation_noise)
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._next = -math.inf

    def observe(self, measurement: Measurement) -> PoseFrame | None:
        """The frame taken at this measurement, or None between frames (or without a pose)."""
        if measurement.ee_pose is None or measurement.t < self._next - TIME_TOLERANCE:
            return None
        position, quat = measurement.ee_pose
        if not (np.isfinite(position).all() and np.isfinite(quat).all()):
            return None  # a frame the camera could not resolve
        self._next = measurement.t + self.period if self._next == -math.inf else self._next + self.period
        while self._next <= measurement.t - TIME_TOLERANCE:  # a long gap: the next frame is still ahead
            self._next += self.period
        x, y, z, w = quat
        rotation = pin.Quaternion(w, x, y, z).toRotationMatrix()
        if self.position_noise > 0:
            position = position + self._rng.normal(0.0, self.position_noise, 3)
        observed = np.array(quat, float)
        if self.orientation_noise > 0:
            rotation = rotation @ pin.exp3(self._rng.normal(0.0, self.orientation_noise, 3))
            noisy = quaternion_xyzw(rotation)
            observed = noisy if noisy @ observed >= 0 else -noisy
        return PoseFrame(measurement.t, np.array(position, float), rotation, observed)
