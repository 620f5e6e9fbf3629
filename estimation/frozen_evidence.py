"""Stall evidence: which joints are frozen, from commanded motion against encoder motion.

Over a sliding window, a joint whose commands should have moved it (the net predicted displacement
above `min_commanded`) but whose encoder moved less than `follow_ratio` of it is evidence of a
freeze; one that followed by more than `free_ratio`, the same way, is evidence against. Net (signed)
sums: a joint reversing moves little and was asked to move little. The evidence moves a log-odds
per joint; the QP plans a joint as
locked above `lock_probability` and releases it only below `release_probability` (hysteresis). A
locked joint gets no command, hence no evidence: every `probe_every` s it is probed — the QP may move
it slowly for `probe_for` s, a motion small enough to be safe whether the joint is frozen or free.
A large predicted motion (above `fast_motion`; on hardware set it above a few encoder ticks) that
does not show at all within
one period is evidence at once: an unannounced freeze under a hard push is locked within two periods.
A joint pushed into a hard stop stalls whether it is frozen or not: the caller names the joints at
each stop (`at_stop`: at the lower one, at the upper one) and motion asked into the stop a joint is
at is weighed neither way; such a stall is reported instead (`stalled_into_stop`: −1 at the lower
stop, +1 at the upper), what a free link that felt its stop does.
"""

from __future__ import annotations

import math

import numpy as np

FAST_RATIO = 0.02  # "neither velocity nor motion": below this fraction of the commanded speed


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def _into_stop(motion: np.ndarray, at_stop: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Joints whose asked motion points into the stop they are at."""
    return ((motion < 0) & at_stop[0]) | ((motion > 0) & at_stop[1])


class FrozenEvidence:
    """Per-joint frozen probability with hysteresis and probing."""

    def __init__(
        self,
        n: int,
        dt: float,
        window: float = 0.03,
        min_commanded: float = 0.002,
        follow_ratio: float = 0.1,
        free_ratio: float = 0.5,
        evidence_step: float = 4.0,
        log_odds_bound: float = 6.0,
        lock_probability: float = 0.5,
        release_probability: float = 0.1,
        probe_every: float = 0.5,
        probe_for: float = 0.06,
        fast_speed: float = 0.1,
    ) -> None:
        self.n, self.dt = n, dt
        self.size = max(2, int(round(window / dt)))
        self.min_commanded, self.follow_ratio, self.free_ratio = min_commanded, follow_ratio, free_ratio
        self.evidence_step, self.bound = evidence_step, log_odds_bound
        self.lock_at, self.release_at = _logit(lock_probability), _logit(release_probability)
        self.probe_every = max(1, int(round(probe_every / dt)))
        self.probe_for = max(self.size + 1, int(round(probe_for / dt)))
        self.fast_speed = fast_speed
        self.reset()

    def reset(self) -> None:
        self.log_odds = np.full(self.n, -self.bound)
        self.locked = np.zeros(self.n, dtype=bool)
        self.proven = np.zeros(self.n, dtype=bool)  # followed a command since the reset: free
        self.declared = np.zeros(self.n, dtype=bool)
        self._commanded = np.zeros((self.size, self.n))
        self._moved = np.zeros((self.size, self.n))
        self._commanded_sum, self._moved_sum = np.zeros(self.n), np.zeros(self.n)
        self._count = 0
        self._last_q: np.ndarray | None = None
        self._since_probe = np.zeros(self.n, dtype=int)
        self._probe_left = np.zeros(self.n, dtype=int)
        self.stalled_into_stop = np.zeros(self.n, dtype=int)  # this period's, see the module's doc

    @property
    def probability(self) -> np.ndarray:
        return 1.0 / (1.0 + np.exp(-self.log_odds))

    @property
    def probing(self) -> np.ndarray:
        return self._probe_left > 0

    def declare(self, joints: np.ndarray) -> None:
        """Joints known to be frozen (told, not inferred): locked for good."""
        self.declared |= joints
        self.log_odds[self.declared] = self.bound
        self.locked |= self.declared

    def observe(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        commanded_velocity: np.ndarray | None,
        predicted_motion: np.ndarray | None,
        at_stop: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """The encoders and joint velocities at the start of a period, the next-step velocity
        commanded one period ago and the displacement it should have given (None: nothing commanded);
        `at_stop`: the joints at their lower and at their upper hard stop."""
        self.stalled_into_stop[:] = 0
        if self._last_q is not None and commanded_velocity is not None:
            asked = np.abs(commanded_velocity)
            hard = asked > self.fast_speed
            if hard.any():
                still = (
                    hard
                    & (np.abs(dq) < FAST_RATIO * asked)
                    & (np.abs(q - self._last_q) < FAST_RATIO * asked * self.dt)
                )
                if at_stop is not None:
                    into = _into_stop(commanded_velocity, at_stop)
                    self._report_stalls_into_stop(still & into, commanded_velocity)
                    still &= ~into
                if still.any():
                    self._weigh_fast(still)
        if self._last_q is not None and predicted_motion is not None:
            slot = self._count % self.size
            commanded, moved = predicted_motion, q - self._last_q
            self._commanded_sum += commanded - self._commanded[slot]  # running window sums
            self._moved_sum += moved - self._moved[slot]
            self._commanded[slot], self._moved[slot] = commanded, moved
            self._count += 1
            if self._count >= self.size:
                self._weigh(self._commanded_sum, self._moved_sum, dq, at_stop)
        self._last_q = q.copy()
        if self.locked.any() or self._probe_left.any():
            self._schedule_probes()

    def release(self, joint: int) -> None:
        """The stall of `joint` was explained otherwise (not declared): unlocked, evidence cleared."""
        if self.declared[joint]:
            return
        self.log_odds[joint] = -self.bound
        self.locked[joint] = False
        self._probe_left[joint] = 0

    def _weigh(
        self,
        commanded: np.ndarray,
        moved: np.ndarray,
        dq: np.ndarray,
        at_stop: tuple[np.ndarray, np.ndarray] | None,
    ) -> None:
        asked = np.abs(commanded) > self.min_commanded
        if not asked.any():
            return
        along = moved * np.sign(commanded)  # net motion in the commanded direction
        asked_speed = np.abs(commanded) / (self.size * self.dt)
        # a frozen joint neither moved nor moves; a free one the model mispredicts still has speed
        stalled = (
            asked
            & (np.abs(moved) < self.follow_ratio * np.abs(commanded))
            & (np.abs(dq) < self.follow_ratio * asked_speed)
        )
        if at_stop is not None:
            into = _into_stop(commanded, at_stop)
            self._report_stalls_into_stop(stalled & into, commanded)
            asked &= ~into
            stalled &= ~into
            if not asked.any():
                return
        followed = asked & (along > self.free_ratio * np.abs(commanded))
        self.proven |= followed
        self.log_odds = np.clip(
            self.log_odds + self.evidence_step * (stalled.astype(float) - followed), -self.bound, self.bound
        )
        self.log_odds[self.declared] = self.bound
        newly = (self.log_odds > self.lock_at) & ~self.locked
        self.locked |= newly
        self.proven &= ~newly
        self.locked &= ~(self.log_odds < self.release_at)
        self._since_probe[newly] = 0
        self._probe_left[~self.locked] = 0

    def _report_stalls_into_stop(self, stalled: np.ndarray, motion: np.ndarray) -> None:
        self.stalled_into_stop[stalled] = np.sign(motion[stalled]).astype(int)

    def _weigh_fast(self, still: np.ndarray) -> None:
        self.log_odds = np.minimum(self.log_odds + self.evidence_step * still, self.bound)
        newly = (self.log_odds > self.lock_at) & ~self.locked
        self.locked |= newly
        self._since_probe[newly] = 0

    def _schedule_probes(self) -> None:
        self._probe_left = np.maximum(self._probe_left - 1, 0)
        self._since_probe[self.locked] += 1
        due = self.locked & ~self.declared & (self._since_probe >= self.probe_every) & (self._probe_left == 0)
        self._probe_left[due] = self.probe_for
        self._since_probe[due] = 0
