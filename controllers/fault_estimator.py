"""The online fault estimator under the QP: encoders, commands and camera frames → FaultBelief.

Every control period it weighs stall evidence (commanded motion against encoder motion) and looks for
encoder jumps: an encoder step that the commanded motion does not explain is the servo's error
changing under a still link (an imprecise joint's new draw), so the offset estimate moves by it at
once. At every camera frame it refits the sparse hidden offsets that explain the observed hand pose.
An offset that takes different values over time is an imprecise joint: its bound is estimated from
the draws seen (the largest |ε| of n draws, scaled by (n + 1)/n, the unbiased estimate of a uniform
bound). Nothing here knows the injected fault.
"""
from __future__ import annotations

import math

import numpy as np

from bpm_control.controllers.fault_belief import FAULTABLE, FaultBelief
from bpm_control.controllers.frozen_evidence import FrozenEvidence
from bpm_control.controllers.offset_fit import OffsetFit
from bpm_control.models.arm import Arm
from bpm_control.models.camera import Camera
from bpm_control.models.fault_schedule import DEFAULT_DEADBAND
from bpm_control.models.plant import DEFAULT_DT, Command, Measurement

POSITION_SIGMA_FLOOR = 1e-3  # m: the fit's position noise when the camera is noise-free
ORIENTATION_SIGMA_FLOOR = 1e-2  # rad
DRAW_CHANGE = math.radians(2.0)  # a joint's offset moving more than this between windows is a new draw
CONVERGED_RESIDUAL = 3.0  # position residual within this many σ: the belief explains the camera
JUMP = math.radians(0.25)  # an encoder step this far from the commanded motion is an encoder jump


class FaultEstimator:
    """`update(measurement, command)` once per control period; returns the current FaultBelief."""

    def __init__(self, arm: Arm, dt: float = DEFAULT_DT, camera: Camera | None = None,
                 deadband: float = DEFAULT_DEADBAND, max_faults: int = 4, window: int = 8) -> None:
        self.arm, self.dt = arm, float(dt)
        self.camera = camera if camera is not None else Camera()
        self.deadband = float(deadband)
        sigma_p = max(self.camera.position_noise, POSITION_SIGMA_FLOOR)
        sigma_r = max(self.camera.orientation_noise, ORIENTATION_SIGMA_FLOOR)
        self.frozen = FrozenEvidence(FAULTABLE, self.dt)
        self.fit = OffsetFit(arm, sigma_p, sigma_r, window=window, max_faults=max_faults)
        self._sigma_p = sigma_p
        self.reset()

    def reset(self) -> None:
        """A new episode: the arm may have been healed or faulted anew."""
        self.frozen.reset()
        self.fit.reset()
        self.camera.reset()
        self._draws: list[list[float]] = [[] for _ in range(FAULTABLE)]
        self._q_at_frame: np.ndarray | None = None
        self._last_q: np.ndarray | None = None
        self._jumped = np.zeros(FAULTABLE, dtype=bool)  # joints whose encoder has jumped: imprecise
        self._bound = np.zeros(FAULTABLE)
        self.belief = FaultBelief()

    def declare_frozen(self, joints: np.ndarray) -> None:
        """Joints the controller was told are frozen (bool mask over joints 1..7)."""
        self.frozen.declare(np.asarray(joints[:FAULTABLE], dtype=bool))

    def update(self, measurement: Measurement, command: Command | None) -> FaultBelief:
        """Weigh this period's evidence. `command` is what the controller sent one period ago."""
        q = measurement.q
        self.frozen.observe(q[:FAULTABLE], None if command is None else command.dq_des[:FAULTABLE])
        if command is not None and self._last_q is not None and command.dq_des.any():
            self._follow_jumps(q[:FAULTABLE] - self._last_q[:FAULTABLE], command.dq_des[:FAULTABLE] * self.dt)
        self._last_q = q.copy()
        frame = self.camera.observe(measurement)
        if frame is not None:
            self._new_frame(q, frame)
        stale = np.zeros(FAULTABLE, dtype=bool)
        if self._q_at_frame is not None:
            travelled = np.abs(q[:FAULTABLE] - self._q_at_frame[:FAULTABLE])
            # a joint whose encoder jumps shows its new draws; the others' draws are unseen until a frame
            stale = (travelled > self.deadband) & (self._bound > 0) & ~self._jumped
        fit = self.fit
        self.belief = FaultBelief(
            frozen_probability=self.frozen.probability.copy(),
            offset_rad=fit.delta.copy(), offset_std_rad=np.where(self._jumped, np.maximum(fit.std, JUMP), fit.std),
            imprecision_rad=self._bound.copy(),
            locked=self.frozen.locked.copy(), probing=self.frozen.probing.copy(), stale=stale,
            unexplained_m=fit.position_residual,
            converged=fit.position_residual <= CONVERGED_RESIDUAL * self._sigma_p)
        return self.belief

    def _follow_jumps(self, moved: np.ndarray, commanded: np.ndarray) -> None:
        """Encoder = link − ε: a step the link cannot have made is −Δε; the link stays where it was."""
        surprise = moved - commanded
        jumped = (np.abs(surprise) > JUMP) & (np.abs(moved) > JUMP) & ~self.frozen.locked
        for j in np.flatnonzero(jumped):
            if self.fit.delta[j] != 0.0:
                self._draws[j].append(float(self.fit.delta[j]))
            self.fit.shift(j, -surprise[j])
            self._draws[j].append(float(self.fit.delta[j]))
            self._jumped[j] = True
        if jumped.any():
            self._bound = self._imprecision()

    def _new_frame(self, q: np.ndarray, frame) -> None:
        closing = self.fit.delta.copy()
        if self.fit.update(q, frame, excluded=self.frozen.locked):  # a window closed: keep its estimates
            for j in np.flatnonzero(closing):
                self._draws[j].append(float(closing[j]))
        self._q_at_frame = q.copy()
        self._bound = self._imprecision()

    def _imprecision(self) -> np.ndarray:
        """The bound of each joint whose estimated error took different values in different windows
        (0: precise)."""
        out = np.zeros(FAULTABLE)
        for j, closed in enumerate(self._draws):
            draws = closed + ([float(self.fit.delta[j])] if self.fit.delta[j] != 0.0 else [])
            if len(draws) >= 2 and (self._jumped[j] or max(draws) - min(draws) > DRAW_CHANGE):
                n = len(draws)
                out[j] = max(abs(d) for d in draws) * (n + 1) / n
        return out
