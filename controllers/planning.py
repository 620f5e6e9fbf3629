"""The planning model: the joint angles one QP step plans with, which joints it locks or probes, and
how wrong that may be — from the fault estimator's belief, or blind from the encoders."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bpm_control.estimation.fault_belief import FaultBelief

PROBE_SPEED = 0.2  # rad/s: the most a probed joint moves (0.7° over a 60 ms probe) ...
LEVER_ARM = 0.6  # m: the longest lever from a joint to the hand; how far a joint's uncertainty reaches


@dataclass
class PlanningModel:
    """What one step plans with: joint angles, locked and probed joints, per-joint uncertainty (rad),
    the extra detection distance it needs, and the unexplained residual (m) with its flag.
    `stop_u` (rad, None: `u`) is how far from the hard stops a joint's believed angle is kept."""

    q: np.ndarray
    locked: np.ndarray
    probing: np.ndarray
    u: np.ndarray
    reach: float
    residual: float
    hidden: bool
    unproven: np.ndarray
    imprecise: bool = False  # an imprecise joint is believed: the model is off by an error it cannot see
    stop_u: np.ndarray | None = None
    stale: np.ndarray | None = None  # imprecise joints moved since the last frame (their error unseen)

    def sampled_models(self, beyond: float) -> list[tuple[np.ndarray, np.ndarray]]:
        """For each stale joint whose uncertainty exceeds `beyond` (rad), the model with that joint
        at either end of its interval, q ± u_j, and the uncertainty left there (u_j halved there).
        Margins widened by |J_d|·u at the model's angles bound where a pair may be, not which way
        it moves: a joint that far off turns the rows themselves (a pair that separates in the
        model approaches in the arm), so its rows are taken at the interval's ends as well. A
        fitted offset's uncertainty is not sampled: under four offsets the dense std would ask for
        8 to 14 more distance passes a step."""
        out: list[tuple[np.ndarray, np.ndarray]] = []
        if self.stale is None or not self.stale.any():
            return out
        for j in np.flatnonzero(self.stale & (self.u > beyond)):
            left = self.u.copy()
            left[j] *= 0.5
            for side in (-1.0, 1.0):
                q = self.q.copy()
                q[j] += side * self.u[j]
                out.append((q, left))
        return out


def blind_model(q: np.ndarray, locked: np.ndarray, residual: float, threshold: float) -> PlanningModel:
    """The encoders as they read, with the joints the stall detector (or a declaration) locks; the
    mismatch monitor's residual above `threshold` (m) flags a hidden fault."""
    none = np.zeros(len(q), dtype=bool)
    return PlanningModel(
        q=q,
        locked=locked,
        probing=none,
        u=np.zeros(len(q)),
        reach=0.0,
        residual=residual,
        hidden=residual > threshold,
        unproven=none,
    )


def believed_model(
    q: np.ndarray,
    belief: FaultBelief,
    declared_frozen: np.ndarray,
    stall_detection: bool,
    probe_duration: float,
) -> PlanningModel:
    """The encoders corrected by the belief's offsets, its locked and probed joints (with
    `stall_detection`; declared joints are locked anyway), and its uncertainty widened by how far a
    probe may move a joint."""
    nv = len(q)
    probing = np.zeros(nv, dtype=bool)
    locked = declared_frozen.copy()
    if stall_detection:
        probing[: len(belief.probing)] = belief.probing
        locked[: len(belief.locked)] |= belief.locked
    u = belief.uncertainty()
    if probing.any():
        u[probing] += PROBE_SPEED * probe_duration
    unproven = np.zeros(nv, dtype=bool)
    unproven[: len(belief.proven)] = ~belief.proven & ~belief.locked
    # An imprecise joint's fitted error is one frame's guess among joints whose errors all wander,
    # and its std does not say how far off that guess may be: its hard stops are kept its whole
    # bound away (a link that meets its stop at speed jolts the whole arm, the light jaw most).
    stop_u = u.copy()
    n = len(belief.imprecision_rad)
    stop_u[:n] = np.maximum(u[:n], belief.imprecision_rad)
    return PlanningModel(
        q=q + belief.model_offset(),
        locked=locked,
        probing=probing & ~declared_frozen,
        u=u,
        reach=LEVER_ARM * float(u.sum()),
        residual=0.0 if belief.converged else belief.unexplained_m,
        hidden=not belief.converged,
        unproven=unproven,
        imprecise=bool(belief.imprecision_rad.any()),
        stop_u=stop_u,
        stale=np.r_[belief.stale, np.zeros(nv - len(belief.stale), dtype=bool)],
    )
