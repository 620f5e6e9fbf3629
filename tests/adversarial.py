"""Adversarial target streams for the safety tests: beyond the limits, into the arm, into the table."""

from __future__ import annotations

import numpy as np

from bpm_control import Arm


def adversarial_targets(arm: Arm, rng: np.random.Generator, count: int) -> list[np.ndarray]:
    """Cycle through three kinds of bad target, `count` in all."""
    targets: list[np.ndarray] = []
    span = arm.upper - arm.lower
    while len(targets) < count:
        kind = len(targets) % 3
        if kind == 0:  # far outside the joint limits
            targets.append(rng.uniform(arm.lower - span, arm.upper + span))
            continue
        for _ in range(10_000):
            q = rng.uniform(arm.lower, arm.upper)
            d = arm.collision_distances(q)
            kinds = np.array([p.kind for p in arm.collision_pairs])
            want = "self" if kind == 1 else "table"
            if (d[kinds == want] < -0.02).any():
                targets.append(q)
                break
    return targets
