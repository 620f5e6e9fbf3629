"""Self-collision and arm–table margins as velocity dampers on the next-step velocity.

For each pair closer than the detection distance, with distance d, margin d_s, Δ = d − d_s and
gradient row J_d (ḋ = J_d·q̇, from coal witness points and normals), require

    J_d·(q̇ + q̈·dt) ≥ −min(sqrt(2·a_d·Δ), Δ/τ_d)            (Δ ≥ 0)
    J_d·(q̇ + q̈·dt) ≥ max(0, min((d_b − d)/τ_d, v_sep·w))    (Δ < 0: no closer; below d_b apart)

with d_b the base margin and w = min(1, (d_s − d_b)/1 mm): how far the model's doubt widened the margin.

Far from the margin the approach speed is capped by what a deceleration a_d can still stop before
it (braking distance); near it the classic damper Δ/τ_d makes d⁺ − d_s ≥ (d − d_s)(1 − dt/τ_d), so
the margin is approached at most exponentially and not crossed (to first order).
Rows are returned as G·q̈ ≤ h.
"""

from __future__ import annotations

import numpy as np

from bpm_control.controllers.step import Inequalities, StepState
from bpm_control.models.arm import DistanceRows
from bpm_control.models.linalg import clamp

DOUBT_FULL_M = (
    1e-3  # a margin widened by this much or more (the model in doubt) gets the full separation speed
)
# how far inside the base margin the first-order dampers may leave a pair with a sure model; deeper
# is the second-order leak of a fast arm (at 3.7 rad/s a step moves a joint 0.02 rad, and the
# curvature of the distance lets the pair close ~2e-5 m a step that the linearised row cannot see)
FIRST_ORDER_SLACK_M = 1e-3


def damper_rows(
    rows: DistanceRows,
    dq: np.ndarray,
    margin: float,
    damper_time: float,
    a_brake: float,
    dt: float,
    max_separation_speed: float = 0.0,
    separate_below: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(G, h) for G·q̈ ≤ h, one row per near pair.

    Inside the margin a pair may not come closer. Closer than `separate_below` (the base margin)
    it is asked to separate, at most at `max_separation_speed` scaled by how far the model's doubt
    widened its margin (× min(1, widening / DOUBT_FULL_M)): where the model is doubtful its motion
    can miss the plan (a wrong fit's gravity sags the jaw onto the table); where it is sure, the
    dampers' first-order slack of a millimetre is left alone, and a pair deeper than that slack
    (the second-order leak of a fast arm) is asked back to it at up to `max_separation_speed`. A
    margin that widens at once only stops the approach: pushing every pair out of it would drive the
    hand off targets near the table.
    """
    J = rows.jacobian
    gap = rows.distance - margin
    braking = np.sqrt(2.0 * a_brake * np.maximum(gap, 0.0))
    doubt = clamp((margin - separate_below) / DOUBT_FULL_M, 0.0, 1.0)
    separation = np.minimum((separate_below - rows.distance) / damper_time, max_separation_speed * doubt)
    # deeper than the dampers' slack, every pair is asked back to it (whatever the doubt)
    leaked = separate_below - FIRST_ORDER_SLACK_M - rows.distance
    separation = np.maximum(separation, np.minimum(leaked / damper_time, max_separation_speed))
    allowed_approach = np.where(gap > 0, np.minimum(braking, gap / damper_time), -np.maximum(separation, 0.0))
    return -J * dt, J @ dq + allowed_approach


class DistanceMargins:
    """Self and table margins on the near pairs, each widened by how far the model's uncertainty can
    move the pair (|J_d|·u); soft in the recovery QP. With a `lookahead` L the rows bound
    J_d·(q̇ + q̈·(dt + L)): an approach is accelerated less the nearer it is to its damper's speed, and
    a speed over it is brought back over dt + L instead of one period, what a position servo whose
    torque ramps can do."""

    name = "margins"
    soft = True
    elastic = False

    def __init__(
        self,
        damper_time: float,
        approach_brake: float,
        separation_speed: float,
        base: float,
        lookahead: float = 0.0,
    ) -> None:
        self.damper_time, self.approach_brake = damper_time, approach_brake
        self.separation_speed, self.base = separation_speed, base
        self.lookahead = lookahead

    def compute(self, step: StepState) -> Inequalities:
        return self._rows(step, step.rows, step.plan.u)

    def _rows(self, step: StepState, rows: DistanceRows, u: np.ndarray) -> Inequalities:
        G, h = damper_rows(
            rows,
            step.dq,
            step.margin + np.abs(rows.jacobian) @ u,
            self.damper_time,
            self.approach_brake,
            step.dt,
            self.separation_speed,
            self.base,
        )
        pairs = rows.pair_index
        if self.lookahead > 0 and len(h):
            # the same allowed approach on the speed dt + L ahead: only the rows' horizon changes
            G, h = np.vstack([G, -rows.jacobian * (step.dt + self.lookahead)]), np.concatenate([h, h])
            pairs = np.concatenate([pairs, pairs])
        return Inequalities(G, h, pairs)


class SampledMargins(DistanceMargins):
    """The same dampers on the near pairs of the models with a far-uncertain joint at either end of
    its interval (`StepState.sampled_rows`): widening by |J_d|·u at the model's angles bounds where
    a pair may be, not which way it moves, and a joint that far off turns the rows themselves.
    Elastic: when they cannot hold with the rest, every other row is kept and these are missed
    least (they would otherwise brake an arm whose model-angle margins hold)."""

    name = "sampled_margins"
    soft = False
    elastic = True

    def compute(self, step: StepState) -> Inequalities:
        blocks = [self._rows(step, rows, u) for rows, u in step.sampled_rows]
        if not blocks:
            nv = len(step.dq)
            return Inequalities(np.zeros((0, nv)), np.zeros(0), np.zeros(0, dtype=int))
        if len(blocks) == 1:
            return blocks[0]
        return Inequalities(
            np.vstack([b.G for b in blocks]),
            np.concatenate([b.h for b in blocks]),
            np.concatenate([b.pair_index for b in blocks]),  # type: ignore[misc]
        )
