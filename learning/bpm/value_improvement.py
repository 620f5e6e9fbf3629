"""ρ = P[Q_φ̂(s, π_φ̂(s)) > Q_θ(s, π_θ(s))] (Algorithm 1's value-improvement probability).

Each critic's estimate is taken as Gaussian around its prediction with the spread of its own TD
residuals (σ_φ̂ for the proposer's critic, σ_θ for the learner's), so
    ρ = Φ( (Q_φ̂ − Q_θ) / √(σ_φ̂² + σ_θ²) ).
"""

from __future__ import annotations

import math


def value_improvement_probability(
    proposer_value: float, learner_value: float, proposer_sigma: float, learner_sigma: float
) -> float:
    """The closed form above; σ's must be positive and finite."""
    for name, s in (("proposer_sigma", proposer_sigma), ("learner_sigma", learner_sigma)):
        if not (s > 0 and math.isfinite(s)):
            raise ValueError(f"{name} must be positive and finite, got {s}")
    z = (proposer_value - learner_value) / math.sqrt(proposer_sigma**2 + learner_sigma**2)
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))
