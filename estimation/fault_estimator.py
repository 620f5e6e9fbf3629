"""The online fault estimator under the QP: encoders, commands and camera frames → FaultBelief.

Every control period it weighs stall evidence (commanded motion against encoder motion) and looks for
encoder jumps: an encoder step that the link's measured motion does not explain is the servo's error
changing under a still link (an imprecise joint's new draw), so the offset estimate moves by it at
once. At every camera frame it refits the sparse hidden offsets that explain the observed hand pose.
An offset that takes different values over time is an imprecise joint: its bound m is estimated from
the draws seen by the method of moments (E|ε| = m/2 for ε ~ U(−m, m), so m̂ = 2·mean|ε̂|, which
single wrong estimates barely move); a bound past the largest a fault can have is no imprecision
but a fit that wandered. The offsets' std is the larger of the sparse fit's and the dense one's (what
the frames pin down when any joint may be off). Nothing here knows the injected fault.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from bpm_control.estimation.camera import Camera, PoseFrame
from bpm_control.estimation.encoder_history import EncoderHistory
from bpm_control.estimation.fault_belief import (
    FAULTABLE,
    MAX_IMPRECISION_RAD,
    FaultBelief,
)
from bpm_control.estimation.frozen_evidence import FrozenEvidence
from bpm_control.estimation.offset_fit import OffsetFit
from bpm_control.models.arm import Arm
from bpm_control.models.fault_schedule import DEFAULT_DEADBAND
from bpm_control.models.plant import DEFAULT_DT, Actuation, Command, Measurement

logger = logging.getLogger(__name__)

POSITION_SIGMA_FLOOR = 1e-3  # m: the fit's position noise when the camera is noise-free
ORIENTATION_SIGMA_FLOOR = 1e-2  # rad
DRAW_CHANGE = math.radians(2.0)  # a joint's offset moving more than this between windows is a new draw
CONVERGED_RESIDUAL = 3.0  # position residual within this many σ: the belief explains the camera
LOST_CAMERA_RESIDUAL = 0.02  # m: what an unreadable frame counts as (the most the margins widen)
JUMP = math.radians(0.25)  # an encoder step this far from the link's measured motion is an encoder jump
PREDICTION_SLACK = 0.25  # ... plus this fraction of the velocity change over the period (integration)
MIN_JUMPS = 3  # a joint is imprecise once its encoder jumped this often (or its windows disagree)
MIN_DRAWS = 3  # ... and this many of its errors were seen
MIN_IMPRECISION = math.radians(3.0)  # smaller: what the fit trades between neighbouring wrist joints
STOP_BAND = math.radians(10.0)  # a believed link this close to a stop (plus 3σ of its offset) is at it
MAX_STOP_BAND = math.radians(15.0)  # ... never wider: an unsure fit must not hide every freeze


class TakeFrame:
    """`update`'s default `frame`: the estimator takes the frame with its own camera."""


TAKE_FRAME = TakeFrame()


class FaultEstimator:
    """`update(measurement, command)` once per control period; returns the current FaultBelief.

    The hand is seen through `camera`: the estimator takes each frame itself, or whoever holds the
    camera (the env, which also builds the policy's observation from it) hands each frame to
    `update(..., frame=...)`, None between frames."""

    def __init__(
        self,
        arm: Arm,
        dt: float = DEFAULT_DT,
        camera: Camera | None = None,
        deadband: float = DEFAULT_DEADBAND,
        max_faults: int = 4,
        window: int = 8,
        actuation: Actuation | str = Actuation.TORQUE,
    ) -> None:
        self.arm, self.dt = arm, float(dt)
        self._lower, self._upper = arm.lower[:FAULTABLE], arm.upper[:FAULTABLE]  # the links' stops
        # what moves the links: "torque" (the planned torques: an imprecise joint's redraw only
        # changes its encoder reading, which shows it) or "servo" (a position loop on the encoder:
        # each new goal moves the link to goal + a new error, which no encoder step shows)
        self.actuation = Actuation.parse(actuation)
        self.camera = camera if camera is not None else Camera()
        self.deadband = float(deadband)
        sigma_p = max(self.camera.position_noise, POSITION_SIGMA_FLOOR)
        sigma_r = max(self.camera.orientation_noise, ORIENTATION_SIGMA_FLOOR)
        self.frozen = FrozenEvidence(FAULTABLE, self.dt)
        self.fit = OffsetFit(arm, sigma_p, sigma_r, window=window, max_faults=max_faults)
        self._sigma_p = sigma_p
        # the encoders by time, each plus the offset shifts its joints' jumps had made by then: a
        # late frame pairs with the reading at its capture, re-expressed in the current offsets
        self._history = EncoderHistory.for_camera(self.camera, self.dt)
        self.reset()

    def reset(self) -> None:
        """A new episode: the arm may have been healed or faulted anew."""
        self.frozen.reset()
        self.fit.reset()
        self.camera.reset()
        self._draws = DrawStats(FAULTABLE)
        self._q_at_frame: np.ndarray | None = None
        self._last_q: np.ndarray | None = None
        self._last_dq: np.ndarray | None = None
        self._last_t: float | None = None
        self._jumps = np.zeros(FAULTABLE, dtype=int)  # encoder jumps seen per joint
        self._bound = np.zeros(FAULTABLE)
        self._shifted = np.zeros(FAULTABLE)  # the offset changes made by encoder jumps so far
        self._history.reset()
        self._framed = False  # whether a frame was fitted since the reset
        self._logged: tuple[tuple, tuple] = ((), ())  # the locked and offset joints last logged
        self.belief = FaultBelief()

    @property
    def probe_duration(self) -> float:
        """Seconds a locked joint is probed for (the QP widens margins by the probe's travel)."""
        return self.frozen.probe_for * self.dt

    def declare_frozen(self, joints: np.ndarray) -> None:
        """Joints the controller was told are frozen (bool mask over joints 1..7)."""
        self.frozen.declare(np.asarray(joints[:FAULTABLE], dtype=bool))

    def update(
        self,
        measurement: Measurement,
        command: Command | None,
        frame: PoseFrame | None | TakeFrame = TAKE_FRAME,
    ) -> FaultBelief:
        """Weigh this period's evidence. `command` is what the controller sent one period ago;
        `frame` the camera's frame at this measurement (None: none this period), taken here by
        default."""
        q, n = measurement.q, FAULTABLE
        expected, moved_link, tolerance = self._motion(measurement, command)
        was_locked = self.frozen.locked.copy()
        self.frozen.observe(
            q[:n],
            measurement.dq[:n],
            None if command is None else command.dq_des[:n],
            expected,
            at_stop=None if command is None else self._at_stops(q[:n]),
        )
        self._feel_stops(q[:n])
        newly_locked = self.frozen.locked & ~was_locked & ~self.frozen.declared
        if newly_locked.any() and expected is not None:
            self._explain_stalls_by_stops(q[:n], expected, newly_locked)
        if (
            moved_link is not None
            and tolerance is not None
            and command is not None
            and self._last_q is not None
            and command.dq_des.any()
        ):
            self._follow_jumps(q[:n] - self._last_q[:n], moved_link, tolerance)
        self._last_q, self._last_dq, self._last_t = q.copy(), measurement.dq.copy(), float(measurement.t)
        self._history.record(measurement.t, self._with_shifts(q))
        if isinstance(frame, TakeFrame):
            frame = self.camera.observe(measurement)
        if frame is not None:
            self._new_frame(frame)
        self.fit.keep_within_stops(q)
        if logger.isEnabledFor(logging.DEBUG):
            self._log_changes(measurement.t)
        stale = self._stale(q)
        if stale.any():
            for j in stale.nonzero()[0]:  # behind a servo a new goal redraws the error: the stop moved
                self.fit.forget_stop(int(j))
        fit = self.fit
        unexplained = fit.position_residual
        pose = measurement.ee_pose
        if pose is not None and not (
            self._framed and np.isfinite(pose[0]).all() and np.isfinite(pose[1]).all()
        ):  # a blind camera, or none of its frames yet, is no evidence of health
            unexplained = max(unexplained, LOST_CAMERA_RESIDUAL)
        self.belief = FaultBelief(
            frozen_probability=self.frozen.probability.copy(),
            offset_rad=fit.delta.copy(),
            offset_std_rad=self._offset_std(),
            imprecision_rad=self._bound.copy(),
            locked=self.frozen.locked.copy(),
            probing=self.frozen.probing.copy(),
            stale=stale,
            # before the first frame no model was checked against the hand: every joint moves gently
            proven=(self.frozen.proven | self.frozen.declared) & self._framed,
            unexplained_m=unexplained,
            converged=unexplained <= CONVERGED_RESIDUAL * self._sigma_p,
        )
        return self.belief

    def _log_changes(self, t: float) -> None:
        """Debug lines when the locked joints or the fitted offset joints change."""
        locked = tuple(int(j) + 1 for j in np.flatnonzero(self.frozen.locked))
        offsets = tuple((int(j) + 1, round(float(np.degrees(self.fit.delta[j])), 1)) for j in self.fit.active)
        if locked != self._logged[0]:
            logger.debug("t=%.3f s: joints believed frozen %s", t, list(locked) or "none")
        if tuple(j for j, _ in offsets) != tuple(j for j, _ in self._logged[1]):
            logger.debug("t=%.3f s: offsets fitted on joints (joint, °) %s", t, list(offsets) or "none")
        self._logged = (locked, offsets)

    def _motion(
        self, measurement: Measurement, command: Command | None
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Since the last period: what the command should have moved each joint (the stall
        evidence), what its link moved by its measured velocities, and the encoder-jump tolerance;
        Nones before a command and a velocity to compare with."""
        if command is None or self._last_dq is None:
            return None, None, None
        n = FAULTABLE
        # over the time that really passed: a bus period is not exactly dt, and at 2 rad/s a
        # 2 ms jitter is a 0.23° step the motion "cannot explain" (read as an encoder jump)
        elapsed = measurement.t - self._last_t if self._last_t is not None else self.dt
        elapsed = elapsed if 0 < elapsed < 10 * self.dt else self.dt
        # toward the planned velocity, or, following a servo that lags its plan, the velocity
        # measured now
        reference = measurement.dq[:n] if self.actuation is Actuation.SERVO else command.dq_des[:n]
        expected = 0.5 * (self._last_dq[:n] + reference) * elapsed
        # the reference for encoder jumps is the link's own motion (a redraw steps the encoder, not
        # its velocity), not the plan: under a wrong model (45° offsets on four joints mis-predict
        # gravity) the links miss the plan by more than a jump every period, and each miss would
        # shift the fit as a "redraw"
        moved_link = 0.5 * (self._last_dq[:n] + measurement.dq[:n]) * elapsed
        tolerance = JUMP + PREDICTION_SLACK * np.abs(measurement.dq[:n] - self._last_dq[:n]) * elapsed
        return expected, moved_link, tolerance

    def _at_stops(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joints whose believed link (encoder + fitted offset) is within `STOP_BAND` + 3σ of its
        lower / upper hard stop: pushed into it they stall, frozen or free, and a lock would drop
        the offset that puts them there. The band's floor is for a fit among imprecise joints,
        which can be degrees off with a small σ."""
        link = q + self.fit.delta
        band = np.minimum(STOP_BAND + 3.0 * self.fit.std, MAX_STOP_BAND)
        return link - self._lower < band, self._upper - link < band

    def _feel_stops(self, q: np.ndarray) -> None:
        """A joint that is not locked and stalled pushed into the stop its believed link is near has
        its link on that stop: its offset is stop − encoder (the fit takes it while the frames agree)."""
        if not self.frozen.stalled_into_stop.any():  # nearly every period: nothing felt
            return
        felt = (self.frozen.stalled_into_stop != 0) & ~self.frozen.locked & ~self.frozen.declared
        for j in np.flatnonzero(felt):
            stop = self._lower[j] if self.frozen.stalled_into_stop[j] < 0 else self._upper[j]
            self.fit.feel_stop(int(j), float(stop - q[j]))

    def _explain_stalls_by_stops(self, q: np.ndarray, pushed: np.ndarray, stalled: np.ndarray) -> None:
        """A joint that just stalled may be free with its link on the hard stop it was pushed
        toward: an offset the fit has not seen (a link on its stop moves the hand little, and a
        locked joint is left out of the fit, so nothing else would find it). Its offset would then
        be stop − encoder; if the window's frames say so, the fit takes it and the joint is not
        locked."""
        for j in np.flatnonzero(stalled & (pushed != 0)):
            stop = self._lower[j] if pushed[j] < 0 else self._upper[j]
            excluded = self.frozen.locked.copy()
            excluded[j] = False
            if self.fit.try_offset(int(j), float(stop - q[j]), excluded):
                self.frozen.release(int(j))
                logger.debug("joint %d stalled on its stop: offset %.1f°", j + 1, math.degrees(stop - q[j]))

    def _stale(self, q: np.ndarray) -> np.ndarray:
        """Imprecise joints that moved since the last frame without a seen draw: their error is
        unseen until the next frame. Behind a servo a seen draw is no help: the next goal moves the
        link to a new unknown error."""
        if self._q_at_frame is None:
            return np.zeros(FAULTABLE, dtype=bool)
        travelled = np.abs(q[:FAULTABLE] - self._q_at_frame[:FAULTABLE])
        unseen = (
            self._jumps < MIN_JUMPS if self.actuation is Actuation.TORQUE else np.ones(FAULTABLE, dtype=bool)
        )
        return (travelled > self.deadband) & (self._bound > 0) & unseen

    def _offset_std(self) -> np.ndarray:
        """The fit's std (at least a jump's for a joint that jumped) or its dense std, the larger."""
        std = np.where(self._jumps > 0, np.maximum(self.fit.std, JUMP), self.fit.std)
        return np.maximum(std, self.fit.dense_std)

    def _follow_jumps(self, moved: np.ndarray, predicted: np.ndarray, tolerance: np.ndarray) -> None:
        """Encoder = link − ε: a step the link cannot have made is −Δε; the link stays where it was."""
        surprise = moved - predicted
        jumped = (np.abs(surprise) > tolerance) & (np.abs(moved) > JUMP) & ~self.frozen.locked
        if not jumped.any():
            return
        for j in np.flatnonzero(jumped):
            if self.fit.delta[j] != 0.0:
                self._draws.add(int(j), self.fit.delta[j])
            self.fit.shift(j, -surprise[j])
            self._shifted[j] -= surprise[j]
            self._draws.add(int(j), self.fit.delta[j])
            self._jumps[j] += 1
        self._bound = self._imprecision()

    def _with_shifts(self, q: np.ndarray) -> np.ndarray:
        out = np.array(q, float)
        out[:FAULTABLE] += self._shifted
        return out

    def _new_frame(self, frame: PoseFrame) -> None:
        """Refit on a frame, paired with the encoders at its capture (older than the history: skipped)."""
        recorded = self._history.at(frame.t)
        if recorded is None:
            return
        q = recorded.copy()
        # link_then = q_then + offset_then = (q_then + shifts_then − shifts_now) + offset_now
        q[:FAULTABLE] -= self._shifted
        self._framed = True
        closing = self.fit.delta.copy()
        if self.fit.update(q, frame, excluded=self.frozen.locked):  # a window closed: keep its estimates
            for j in np.flatnonzero(closing):
                self._draws.add(int(j), closing[j])
        self._q_at_frame = q.copy()
        self._bound = self._imprecision()

    def _imprecision(self) -> np.ndarray:
        """The bound of each joint whose estimated error took different values over time (0: precise)."""
        current = self.fit.delta
        d = self._draws
        has = current != 0.0
        n = d.count + has
        high = np.where(has, np.maximum(d.high, current), d.high)
        low = np.where(has, np.minimum(d.low, current), d.low)
        mean_abs = (d.abs_sum + np.abs(current) * has) / np.maximum(n, 1)
        varies = (n >= MIN_DRAWS) & ((self._jumps >= MIN_JUMPS) | (high - low > DRAW_CHANGE))
        bound = 2.0 * mean_abs
        # beyond the largest servo error a fault can have, the estimates did not see draws: the fit
        # wandered (a wrong set of joints explained the first frames) and the current one stands
        return np.where(varies & (bound >= MIN_IMPRECISION) & (bound <= MAX_IMPRECISION_RAD), bound, 0.0)


class DrawStats:
    """Per joint: how many error values were seen, their lowest, highest and summed magnitude."""

    def __init__(self, n: int) -> None:
        self.count = np.zeros(n, dtype=int)
        self.abs_sum = np.zeros(n)
        self.low = np.full(n, np.inf)
        self.high = np.full(n, -np.inf)

    def add(self, joint: int, value: float) -> None:
        self.count[joint] += 1
        self.abs_sum[joint] += abs(value)
        self.low[joint] = min(self.low[joint], value)
        self.high[joint] = max(self.high[joint], value)
