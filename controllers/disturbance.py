"""A joint-torque disturbance observer: what the model's dynamics do not explain (contact, a held object).

Computed torque makes a joint as stiff as its inertia: kp·M_jj, so a 0.2 N·m contact couple on the
light wrist (M_77 ≈ 2·10⁻⁴ kg·m²) turns it by half a radian. The observer estimates the unmodelled
torque from the motion the last command produced,

    τ̂ ← τ̂ + α·(M(q)·(q̇ − q̇_prev)/dt + h(q, q̇) − τ_prev − τ̂),     α = ω·dt / (1 + ω·dt),

a first-order low-pass of bandwidth ω; the QP then plans with h − τ̂, so the torque it commands
cancels the disturbance and the joint keeps its planned motion. Off by default: a reach has no
contact to reject, and the fault estimator reads an unexplained stall as evidence, not as a load.
"""

from __future__ import annotations

import math

import numpy as np


class DisturbanceObserver:
    """`update(M, h, dq, locked)` once per control step before planning; `record(tau)` with what
    was sent. A new episode takes a new observer."""

    def __init__(
        self, nv: int, dt: float, bandwidth_hz: float, observed: np.ndarray, limit: np.ndarray
    ) -> None:
        if not (math.isfinite(bandwidth_hz) and bandwidth_hz > 0):
            raise ValueError(f"disturbance observer bandwidth must be > 0 Hz, got {bandwidth_hz!r}")
        omega_dt = 2.0 * math.pi * bandwidth_hz * dt
        self.alpha = omega_dt / (1.0 + omega_dt)
        self.bandwidth_hz = float(bandwidth_hz)
        self.dt = dt
        self.observed = np.asarray(observed, bool)  # joints whose disturbance is estimated (not the jaw)
        self.limit = np.asarray(limit, float)  # |τ̂| is kept within this (the joints' torque limits)
        self.estimate = np.zeros(nv)
        self._dq: np.ndarray | None = None
        self._tau: np.ndarray | None = None

    def update(self, M: np.ndarray, h: np.ndarray, dq: np.ndarray, locked: np.ndarray) -> np.ndarray:
        """The disturbance estimate (N·m / N) for this step; locked joints carry none."""
        if self._dq is not None and self._tau is not None:
            unexplained = M @ ((dq - self._dq) / self.dt) + h - self._tau
            self.estimate += self.alpha * (unexplained - self.estimate)
        self.estimate[~self.observed | locked] = 0.0
        np.clip(self.estimate, -self.limit, self.limit, out=self.estimate)
        self._dq = dq.copy()
        return self.estimate

    def record(self, tau: np.ndarray) -> None:
        """The torque the plant was sent this step (after the clip)."""
        self._tau = np.asarray(tau, float).copy()
