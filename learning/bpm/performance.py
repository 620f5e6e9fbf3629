"""What an episode's outcome says about which behaviour suits the arm (Bayesian Policy Reuse's
performance model, the observation the paper's eq. 3 conditions on).

Hypothesis H_k: behaviour k suits this arm — executed, it succeeds with probability `suited`; any
other behaviour succeeds with probability `unsuited`. An episode is executed in shares w_j by the
behaviours j (the proposer on accepted steps, the learner on the rest; a share not credited to any
candidate says nothing), so

    log P(outcome | H_k) = Σ_j w_j·log p_j(outcome | H_k) = const + w_k·log(p_suited / p_unsuited)

with p(success) = suited / unsuited and p(failure) = 1 − suited / 1 − unsuited. Only the behaviours
that acted learn anything; the TD residuals (belief.py) speak for all members every episode, this
speaks for the actors: a critic can explain the arm's returns while its actor fails on it.
"""

from __future__ import annotations

import math

import numpy as np


def outcome_log_likelihood(
    executed_share: np.ndarray, success: bool, suited: float, unsuited: float
) -> np.ndarray:
    """log P(outcome | H_k) up to a constant, for every behaviour k, from each one's share of the
    episode's executed actions [K] (summing to at most 1)."""
    if not 0 < unsuited < suited < 1:
        raise ValueError(f"need 0 < unsuited < suited < 1, got suited={suited}, unsuited={unsuited}")
    share = _shares(executed_share)
    ratio = math.log(suited / unsuited) if success else math.log((1 - suited) / (1 - unsuited))
    return share * ratio


def error_log_likelihood(
    executed_share: np.ndarray, final_error_m: float, suited_m: float, unsuited_m: float
) -> np.ndarray:
    """As `outcome_log_likelihood`, for a graded outcome: the hand's final distance to the target,
    exponentially distributed with mean `suited_m` when the executed behaviour suits the arm and
    `unsuited_m` when it does not:  w_k·[log(unsuited/suited) − e·(1/suited − 1/unsuited)]."""
    if not 0 < suited_m < unsuited_m:
        raise ValueError(f"need 0 < suited_m < unsuited_m, got suited_m={suited_m}, unsuited_m={unsuited_m}")
    if not (math.isfinite(final_error_m) and final_error_m >= 0):
        raise ValueError(f"final_error_m must be a distance ≥ 0, got {final_error_m}")
    share = _shares(executed_share)
    return share * (math.log(unsuited_m / suited_m) - final_error_m * (1 / suited_m - 1 / unsuited_m))


def _shares(executed_share: np.ndarray) -> np.ndarray:
    share = np.asarray(executed_share, dtype=np.float64)
    if share.ndim != 1 or (share < 0).any() or float(share.sum()) > 1 + 1e-6:
        raise ValueError(f"executed shares must be ≥ 0 and sum to at most 1, got {share!r}")
    return share
