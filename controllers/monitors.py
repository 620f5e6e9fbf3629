"""Fault evidence the controller can see: stalled joints and a model / observation mismatch."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bpm_control.models.arm import Arm


class StallDetector:
    """Declares a joint frozen when, over a window, it was commanded to move but its encoder did not.

    Each period pairs the motion commanded for it (|v⁺|·dt) with the motion the encoder then showed.
    A declaration expires after `release_time` so that a joint only blocked for a while (a hard stop,
    a transient) is probed again; a truly frozen joint is declared again one window later.
    """

    def __init__(
        self,
        nq: int,
        dt: float,
        window: float = 0.03,
        min_commanded: float = 0.005,
        follow_ratio: float = 0.1,
        release_time: float = 0.5,
    ) -> None:
        self.nq, self.dt = nq, dt
        self.size = max(2, int(round(window / dt)))
        self.min_commanded = min_commanded
        self.follow_ratio = follow_ratio
        self.release_steps = max(1, int(round(release_time / dt)))
        self.reset()

    def reset(self) -> None:
        self._commanded = np.zeros((self.size, self.nq))  # ring buffers of per-period motion
        self._moved = np.zeros((self.size, self.nq))
        self._count = 0
        self._last_q: np.ndarray | None = None
        self._pending: np.ndarray | None = None
        self._declared_for = np.zeros(self.nq, dtype=int)  # periods left; 0 = not declared

    @property
    def stalled(self) -> np.ndarray:
        return self._declared_for > 0

    def observe(self, q: np.ndarray) -> np.ndarray:
        """Feed the measured q at the start of a period; returns which joints are declared stalled."""
        np.maximum(self._declared_for - 1, 0, out=self._declared_for)
        if self._last_q is not None and self._pending is not None:
            slot = self._count % self.size
            self._commanded[slot] = self._pending
            np.abs(q - self._last_q, out=self._moved[slot])
            self._count += 1
            if self._count >= self.size:
                commanded = self._commanded.sum(axis=0)
                stall = (commanded > self.min_commanded) & (
                    self._moved.sum(axis=0) < self.follow_ratio * commanded
                )
                self._declared_for[stall & (self._declared_for == 0)] = self.release_steps
        self._last_q = q.copy()
        return self.stalled

    def commanded(self, next_velocity: np.ndarray) -> None:
        """The velocity commanded for the period that follows the last `observe`."""
        self._pending = np.abs(next_velocity) * self.dt


class MismatchMonitor:
    """Residual between FK(measured q) and the observed end-effector position.

    A residual above `threshold` (m) means the model no longer describes the arm: a hidden fault.
    """

    def __init__(self, arm: Arm, threshold: float = 0.01) -> None:
        self.arm = arm
        self.threshold = threshold
        self._frame = arm.model.getFrameId(arm.ee_frame)

    def residual(self, q: np.ndarray, observed_position: np.ndarray) -> float:
        """|FK(q) − observed| of the hand position (m)."""
        pin.forwardKinematics(self.arm.model, self.arm.data, q)
        model_position = pin.updateFramePlacement(self.arm.model, self.arm.data, self._frame).translation
        return float(np.linalg.norm(model_position - observed_position))
