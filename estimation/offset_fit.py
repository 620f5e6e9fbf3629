"""Hidden joint offsets from the observed hand pose: a sparse Gauss–Newton fit over a window of frames.

Each camera frame pairs the encoder angles q with the observed hand pose (p, R). The residual of a
frame under offsets δ is (p(q + δ) − p, log₃(Rᵀ R(q + δ))), each part divided by its noise σ, with
exact Jacobians from Pinocchio (frame Jacobian, Jlog₃). Most joints are healthy, so δ is sparse:
joints enter the fit by a score test (the cost drop a joint would give, χ²₁ against `add_threshold`,
the best of the top candidates chosen by a real fit) and leave it by a Wald test (δ_j² / var_j below
`drop_threshold`). A frame the current estimate cannot explain (χ²₆ above `change_threshold`) starts a
new window: the fault changed (an onset, or an imprecise joint's new draw). Offsets are kept where the
links stay within their hard stops over the window. A link felt on its stop (a free joint pushed
into it stalled: `feel_stop`) pins that joint's offset to stop − encoder, within `LIMIT_SLACK`, while
the frames agree: the hand alone cannot tell a link on its stop from one a few degrees short when
imprecise neighbours can take up the difference. `std` is the sparse fit's (given its joints),
`dense_std` what the frames pin down when any joint may be off (the elbow the hand cannot show).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bpm_control.estimation.camera import PoseFrame
from bpm_control.models.arm import Arm
from bpm_control.models.linalg import clamp, solve

MAX_STEP = 0.5  # rad: one Gauss–Newton step moves an offset at most this far
DAMPING = 1e-9  # Levenberg–Marquardt damping of the normal equations
CONVERGED_STEP = 1e-7  # rad: a step this small ends the iterations
BACKTRACKS = 6  # halvings of a step that raises the cost before the fit stops where it is
LIMIT_SLACK = 0.02  # rad: how far past a hard stop a link may seem (its compliance, the fit's noise)
DENSE_FROM = 2  # large offsets the fit needs before its dense std counts (another set of joints could do)
DENSE_OFFSET = np.radians(20.0)  # rad: an offset this large can put the elbow on another branch
CANDIDATES = 3  # joints tried by a real fit when the score test says one should enter
LINEARIZED_KEPT = 64  # frames' linearisations kept: a window's 8 at its last few offset estimates


class OffsetFit:
    """Sparse offsets δ (one per revolute joint) that explain the observed hand poses."""

    def __init__(
        self,
        arm: Arm,
        position_sigma: float = 1e-3,
        orientation_sigma: float = 1e-2,
        window: int = 8,
        max_faults: int = 4,
        iterations: int = 8,
        add_threshold: float = 30.0,
        drop_threshold: float = 9.0,
        change_threshold: float = 60.0,
        prior_std: float = 0.5,
    ) -> None:
        self.arm, self.model = arm, arm.model
        self.data = arm.model.createData()  # its own: the controller's data holds the step's kinematics
        self.frame = arm.model.getFrameId(arm.ee_frame)
        self.n = arm.nq - 1
        self._lower, self._upper = arm.lower[: self.n], arm.upper[: self.n]
        self.sigma = np.r_[np.full(3, position_sigma), np.full(3, orientation_sigma)]
        self._sigma_p, self._sigma_o = self.sigma[:3].copy(), self.sigma[3:].copy()
        self.window, self.max_faults, self.iterations = window, max_faults, iterations
        self.add_threshold, self.drop_threshold = add_threshold, drop_threshold
        self.change_threshold = change_threshold
        self.prior_std = prior_std  # rad: how large an offset may be before any frame (dense_std)
        self.reset()

    def reset(self) -> None:
        self.samples: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        # (q, p, R, δ) → that frame's whitened residual and Jacobian rows (see `_linearize`)
        self._linearized: dict[tuple[bytes, ...], tuple[np.ndarray, np.ndarray]] = {}
        self.delta = np.zeros(self.n)
        self.active: list[int] = []
        self.std = np.zeros(self.n)
        self.dense_std = np.zeros(self.n)
        self._bounds = (np.full(self.n, -np.inf), np.full(self.n, np.inf))  # _physical_bounds, per frame
        self.felt = (np.full(self.n, -np.inf), np.full(self.n, np.inf))  # offsets a felt stop allows
        self._explained: tuple[list[int], np.ndarray] | None = None  # the last fit that explained its window
        self.cost = 0.0
        self.position_residual = 0.0

    # --- residuals ---------------------------------------------------------------------------------
    def _linearize(self, samples: list, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Whitened residuals r (6N) and their Jacobian J (6N × n) with respect to δ.

        Each frame's block is kept for the offsets it was taken at: a new frame refits the window
        from the last fit's offsets, at which its other frames were linearised by that fit's last
        iterate, and the new frame itself by `explains` (the same numbers, not recomputed)."""
        n, model, data, frame = self.n, self.model, self.data, self.frame
        sigma_p, sigma_o = self._sigma_p, self._sigma_o
        r = np.empty(6 * len(samples))
        J = np.empty((6 * len(samples), n))
        qm = np.empty(model.nq)
        at = delta.tobytes()
        for k, (q, p_obs, R_obs) in enumerate(samples):
            o = 6 * k
            key = (q.tobytes(), p_obs.tobytes(), R_obs.tobytes(), at)
            kept = self._linearized.get(key)
            if kept is not None:
                r[o : o + 6], J[o : o + 6] = kept
                continue
            qm[:] = q
            qm[:n] += delta
            pin.computeJointJacobians(model, data, qm)  # forward kinematics too
            M = pin.updateFramePlacement(model, data, frame)
            Jf = pin.getFrameJacobian(model, data, frame, pin.LOCAL)
            R = M.rotation
            R_err = R_obs.T @ R
            r[o : o + 3] = (M.translation - p_obs) / sigma_p
            r[o + 3 : o + 6] = pin.log3(R_err) / sigma_o
            J[o : o + 3] = R @ Jf[:3, :n] / sigma_p[:, None]
            J[o + 3 : o + 6] = pin.Jlog3(R_err) @ Jf[3:, :n] / sigma_o[:, None]
            if len(self._linearized) >= LINEARIZED_KEPT:  # the oldest goes
                del self._linearized[next(iter(self._linearized))]
            self._linearized[key] = (r[o : o + 6].copy(), J[o : o + 6].copy())
        return r, J

    def _gauss_newton(
        self, active: list[int], delta: np.ndarray
    ) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """Fit δ on `active` (others fixed at 0) from `delta`: (δ, cost, r, J) at the result."""
        low, high = self._bounds
        delta = delta.copy()
        delta[active] = clamp(delta[active], low[active], high[active])  # the window's stops move
        r, J = self._linearize(self.samples, delta)
        cost = float(r @ r)
        for _ in range(self.iterations if active else 0):
            JA = J[:, active]
            step = -solve(JA.T @ JA + DAMPING * np.eye(len(active)), JA.T @ r)
            step = clamp(step, -MAX_STEP, MAX_STEP)
            # backtracking: a step is taken only if it lowers the cost. A full Gauss–Newton step on
            # a far-off branch (large offsets, one frame after a window restart) can overshoot into
            # another basin that explains the hand far worse than where it started
            for _ in range(BACKTRACKS):
                trial = delta.copy()
                trial[active] = np.angle(np.exp(1j * (delta[active] + step)))  # wrapped to (−π, π]
                trial[active] = clamp(trial[active], low[active], high[active])
                r_trial, J_trial = self._linearize(self.samples, trial)
                if float(r_trial @ r_trial) <= cost:
                    break
                step = 0.5 * step
            else:
                break
            delta, r, J, cost = trial, r_trial, J_trial, float(r_trial @ r_trial)
            if np.abs(step).max() < CONVERGED_STEP:
                break
        return delta, cost, r, J

    def _physical_bounds(self, felt: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The offsets that keep every window frame's links within their hard stops (a link cannot
        sit past its stop: a fit that puts it there is another arm's, e.g. an elbow-flipped branch),
        and with `felt` where a felt stop puts them."""
        q = np.array([s[0][: self.n] for s in self.samples])
        low, high = self._lower - q.min(axis=0) - LIMIT_SLACK, self._upper - q.max(axis=0) + LIMIT_SLACK
        if felt:
            low, high = np.maximum(low, self.felt[0]), np.minimum(high, self.felt[1])
        return low, np.maximum(high, low)

    def feel_stop(self, joint: int, offset: float) -> None:
        """`joint`'s link was felt on a hard stop: its offset is `offset` (stop − encoder) within
        `LIMIT_SLACK`, from the next frame's fit on (while the frames agree)."""
        self.felt[0][joint], self.felt[1][joint] = offset - LIMIT_SLACK, offset + LIMIT_SLACK

    def forget_stop(self, joint: int) -> None:
        """`joint`'s felt stop no longer holds (its error was redrawn, or it is locked)."""
        self.felt[0][joint], self.felt[1][joint] = -np.inf, np.inf

    @property
    def _pinned(self) -> list[int]:
        """Joints whose felt stop rules out a zero offset: they carry one whatever the tests say."""
        return np.flatnonzero((self.felt[0] > 0.0) | (self.felt[1] < 0.0)).tolist()

    def keep_within_stops(self, q: np.ndarray) -> None:
        """Bring the offsets back to where the links at these encoder angles are within their hard
        stops: a link cannot be past its stop at any reading, between frames too (the arm moves on
        from the last frame, and a fit pinned at a stop would put the link beyond it)."""
        n = self.n
        low = self._lower - q[:n] - LIMIT_SLACK
        high = self._upper - q[:n] + LIMIT_SLACK
        self.delta = clamp(self.delta, np.minimum(low, 0.0), np.maximum(high, 0.0))

    def shift(self, joint: int, change: float) -> None:
        """Joint `joint`'s offset changed by `change` now (seen elsewhere: an encoder step its link
        did not make). The window's frames keep their evidence on every joint: each is re-expressed
        in the new offset (its link, q + δ, unchanged: q_j − change), so a window is not emptied by
        an imprecise neighbour's every redraw."""
        self.delta[joint] = float(np.angle(np.exp(1j * (self.delta[joint] + change))))
        if self._explained is not None:
            self._explained[1][joint] = self.delta[joint]
            self._explained = (sorted({*self._explained[0], joint}), self._explained[1])
        self.forget_stop(joint)
        if joint not in self.active:
            self.active = sorted([*self.active, joint])
        for q, _, _ in self.samples:
            q[joint] -= change

    # --- one frame -----------------------------------------------------------------------------------
    def explains(self, q: np.ndarray, frame: PoseFrame) -> bool:
        """Whether the current estimate explains this frame within the noise (χ²₆ test)."""
        r, _ = self._linearize([(q, frame.position, frame.rotation)], self.delta)
        return float(r @ r) <= self.change_threshold

    def update(self, q: np.ndarray, frame: PoseFrame, excluded: np.ndarray) -> bool:
        """Add a frame and refit; `excluded` joints (locked as frozen) carry no offset. Returns
        whether the frame started a new window (the fault changed)."""
        changed = bool(self.samples) and not self.explains(q, frame)
        if changed:
            self.samples = []
        self.samples.append((np.array(q, float), frame.position, frame.rotation))
        del self.samples[: -self.window]
        for j in [j for j in self.active if excluded[j]]:
            self.active.remove(j)
            self.delta[j] = 0.0
        for locked in np.flatnonzero(np.asarray(excluded[: self.n], dtype=bool)):
            self.forget_stop(int(locked))
        active, delta, cost, r, J = self._refit(excluded, felt=True)
        if np.isfinite(self.felt[0]).any():
            # a felt stop the frames contradict (the stall was something else, or the fault changed
            # since) is let go: the fit without it must not explain the window better by the score
            # test's threshold
            free = self._refit(excluded, felt=False)
            if cost - free[2] > self.add_threshold:
                self.felt = (np.full(self.n, -np.inf), np.full(self.n, np.inf))
                active, delta, cost, r, J = free
            self._bounds = self._physical_bounds()  # with the felt stops that are kept
        if cost > self.change_threshold * len(self.samples):  # worse than an unexplained frame, on average
            active, delta, cost, r, J = min(
                [(active, delta, cost, r, J), *self._rescues(excluded)], key=lambda fit: fit[2]
            )
        if cost <= self.change_threshold * len(self.samples):
            self._explained = (list(active), delta.copy())
        self.active = active
        self.delta, self.cost = delta, cost
        self.position_residual = float(np.linalg.norm(r[-6:-3] * self.sigma[:3]))
        self._update_std(J)
        self._update_dense_std(J, excluded)
        return changed

    def try_offset(self, joint: int, value: float, excluded: np.ndarray) -> bool:
        """Refit the window from `joint`'s offset set to `value` (a hypothesis from elsewhere: its
        link felt a hard stop) — with the current joints, and afresh with the others chosen by the
        score and Wald tests (the current ones may be a wrong set that leaves no room) — and take the
        better if it explains the frames better than the current estimate by the score test's
        threshold. Returns whether it was taken."""
        if not self.samples:
            return False
        r, _ = self._linearize(self.samples, self.delta)
        keep = sorted({joint, *(j for j in self._pinned if not excluded[j])})  # and the felt stops'
        starts = []
        if len({*self.active, *keep}) <= self.max_faults:
            start = self.delta.copy()
            start[joint] = value
            starts.append((sorted({*self.active, *keep}), start))
        fresh = np.where(np.isin(np.arange(self.n), keep), self.delta, 0.0)
        fresh[joint] = value
        starts.append((keep, fresh))
        fits = [self._search(active, start, excluded, keep=keep) for active, start in starts]
        active, delta, cost, r_new, J = min(fits, key=lambda fit: fit[2])
        if float(r @ r) - cost < self.add_threshold:
            return False
        self.active, self.delta, self.cost = active, delta, cost
        self.position_residual = float(np.linalg.norm(r_new[-6:-3] * self.sigma[:3]))
        self._update_std(J)
        self._update_dense_std(J, excluded)
        return True

    def _rescues(
        self, excluded: np.ndarray
    ) -> list[tuple[list[int], np.ndarray, float, np.ndarray, np.ndarray]]:
        """Fits from other starts, for a window its fit cannot explain (a Gauss–Newton from the last
        estimate can end on a far branch that explains the hand worse than the truth): from the last
        estimate that explained its window, and afresh from no offsets (the felt stops' joints at
        their stops either way)."""
        pinned = [j for j in self._pinned if not excluded[j]]
        low, high = self._bounds
        starts = [] if self._explained is None else [self._explained]
        starts.append(([], np.zeros(self.n)))
        fits = []
        for active, start in starts:
            start = start.copy()
            start[pinned] = 0.5 * (low[pinned] + high[pinned])
            active = sorted({*(j for j in active if not excluded[j]), *pinned})
            start[[j for j in range(self.n) if j not in active]] = 0.0
            fits.append(self._search(active, start, excluded, keep=pinned))
        return fits

    def _refit(
        self, excluded: np.ndarray, felt: bool
    ) -> tuple[list[int], np.ndarray, float, np.ndarray, np.ndarray]:
        """This frame's fit from the current estimate, with or without the felt stops: (joints, δ,
        cost, r, J); the estimate itself is left as it was."""
        pinned = [j for j in self._pinned if not excluded[j]] if felt else []
        self._bounds = self._physical_bounds(felt)  # the window's, for every fit of this frame
        return self._search(sorted({*self.active, *pinned}), self.delta, excluded, keep=pinned)

    def _search(
        self, active: list[int], start: np.ndarray, excluded: np.ndarray, keep: list[int]
    ) -> tuple[list[int], np.ndarray, float, np.ndarray, np.ndarray]:
        """Gauss–Newton on `active` from `start`, then joints in by the score test and out by the Wald
        test (never those in `keep`): (joints, δ, cost, r, J); the estimate itself is left as it was."""
        kept = self.active
        self.active = list(active)
        try:
            delta, cost, r, J = self._gauss_newton(self.active, start)
            delta, cost, r, J = self._add_joints(delta, cost, r, J, excluded)
            delta, cost, r, J = self._drop_joints(delta, cost, r, J, keep=keep)
            return list(self.active), delta, cost, r, J
        finally:
            self.active = kept

    def _add_joints(self, delta, cost, r, J, excluded):
        while len(self.active) < self.max_faults:
            free = [j for j in range(self.n) if j not in self.active and not excluded[j]]
            if not free:
                break
            g, h = J[:, free].T @ r, np.maximum((J[:, free] ** 2).sum(axis=0), 1e-12)
            score = g * g / h
            if score.max() < self.add_threshold:
                break
            best = None
            for idx in np.argsort(score)[::-1][:CANDIDATES]:
                trial = [*self.active, free[idx]]
                fit = self._gauss_newton(trial, delta)
                if best is None or fit[1] < best[1][1]:
                    best = (trial, fit)
            if cost - best[1][1] < self.add_threshold:
                break
            self.active = sorted(best[0])
            delta, cost, r, J = best[1]
        return delta, cost, r, J

    def _drop_joints(self, delta, cost, r, J, keep=()):
        """Wald tests on the active joints but those in `keep` (pinned by a felt stop: known, so
        the others' variances are given them, not confounded with them)."""
        while True:
            tested = [j for j in self.active if j not in keep]
            if not tested:
                break
            JA = J[:, tested]
            variance = np.diag(np.linalg.inv(JA.T @ JA + DAMPING * np.eye(len(tested))))
            wald = delta[tested] ** 2 / variance
            weakest = int(np.argmin(wald))
            if wald[weakest] >= self.drop_threshold:
                break
            delta = delta.copy()
            delta[tested[weakest]] = 0.0
            self.active.remove(tested[weakest])
            delta, cost, r, J = self._gauss_newton(self.active, delta)
        return delta, cost, r, J

    def _update_dense_std(self, J: np.ndarray, excluded: np.ndarray) -> None:
        """Each joint's std as if any free joint could carry an offset (prior std `prior_std`): what
        the window's frames themselves pin down. The sparse fit's std holds only given its joints; a
        wrong set of joints that explains the hand (the elbow elsewhere) is invisible to it. Only once
        the fit needs `DENSE_FROM` offsets of `DENSE_OFFSET` or more: a healthy arm, one offset or
        small errors (an imprecise joint's, whose draws restart the window and would keep the dense
        std wide for good) leave no other branch to explain the hand."""
        self.dense_std = np.zeros(self.n)
        free = np.flatnonzero(~np.asarray(excluded[: self.n], dtype=bool))
        large = int(np.sum(np.abs(self.delta) >= DENSE_OFFSET))
        if len(free) and self.samples and large >= DENSE_FROM:
            JF = J[:, free]
            information = JF.T @ JF + np.eye(len(free)) / self.prior_std**2
            self.dense_std[free] = np.sqrt(np.diag(np.linalg.inv(information)))

    def _update_std(self, J: np.ndarray) -> None:
        """The active joints' stds: a pinned joint's is its felt interval's (uniform), the others'
        given it."""
        self.std = np.zeros(self.n)
        pinned = [j for j in self._pinned if j in self.active]
        self.std[pinned] = LIMIT_SLACK / np.sqrt(3.0)
        fitted = [j for j in self.active if j not in pinned]
        if fitted:
            JA = J[:, fitted]
            self.std[fitted] = np.sqrt(np.diag(np.linalg.inv(JA.T @ JA + DAMPING * np.eye(len(fitted)))))
