"""The confidence β over ensemble members (the paper's eq. 2), from bootstrapped TD residuals.

    β_t(k) ∝ β_{t−1}(k) · exp( ℓ_k / T ),  ℓ_k = Σ_i log N(δ_ik; 0, σ²)
    δ_ik = r_i + γ·Q_k(s'_i, π_k(s'_i)) − Q_k(s_i, a_i)       (bootstrapped: truncation adds no bias)
    σ²  = running robust (median-based) residual variance of the best-fitting member: the noise
          floor a critic that explains this arm reaches (fitted, never a constant)
    z²  clipped at `outlier_z`² per transition
    ℓ_k − max ℓ ≥ −`episode_cap` · n/n_ref   (one episode of n_ref steps moves a log-odds by at most
                                              episode_cap: one wild episode cannot undo several)
    log-odds against the best member kept within `max_log_odds`   (evidence saturates: a later change shows)
    β   = (1 − ε)·posterior + ε/K                                (the floor: β never collapses to 0)
Per-step and per-episode updates see the same evidence (the sum over the episode's transitions).
"""

from __future__ import annotations

import math

import numpy as np

CHI2_1_MEDIAN = 0.4549364  # median of a χ² variable with one degree of freedom


class MemberBelief:
    def __init__(
        self,
        k: int,
        temperature: float = 1.0,
        floor: float = 0.02,
        outlier_z: float = 3.0,
        sigma_decay: float = 0.9,
        n_ref: int = 50,
        max_log_odds: float = 10.0,
        episode_cap: float = 4.0,
        initial: np.ndarray | None = None,
    ) -> None:
        if k < 1:
            raise ValueError(f"need at least one member, got {k}")
        if (
            temperature <= 0
            or not 0 <= floor < 1
            or outlier_z <= 0
            or not 0 <= sigma_decay < 1
            or n_ref < 1
            or max_log_odds <= 0
            or episode_cap <= 0
        ):
            raise ValueError(
                f"bad belief settings: temperature={temperature}, floor={floor}, outlier_z={outlier_z}, "
                f"sigma_decay={sigma_decay}, n_ref={n_ref}, max_log_odds={max_log_odds}, "
                f"episode_cap={episode_cap}"
            )
        self.k = k
        self.temperature, self.floor, self.outlier_z = temperature, floor, outlier_z
        self.sigma_decay, self.n_ref, self.max_log_odds = sigma_decay, n_ref, max_log_odds
        self.episode_cap = episode_cap
        if initial is None:
            initial = np.full(k, 1.0 / k)
        initial = np.asarray(initial, dtype=np.float64)
        if initial.shape != (k,) or not (initial > 0).all():
            raise ValueError(f"the initial belief must be {k} positive numbers, got {initial!r}")
        self.log_posterior = np.log(initial / initial.sum())
        self.sigma2 = math.nan  # fitted on the first residuals seen

    @property
    def beta(self) -> np.ndarray:
        post = np.exp(self.log_posterior - self.log_posterior.max())
        post /= post.sum()
        return (1 - self.floor) * post + self.floor / self.k

    @property
    def sigma(self) -> float:
        return math.sqrt(self.sigma2)

    @property
    def confidence(self) -> float:
        """c(β) = 1 − H(β)/log K: 0 while β is uniform, → 1 as it settles on one member."""
        if self.k == 1:
            return 1.0
        b = self.beta
        return float(1.0 - (-(b * np.log(b)).sum()) / math.log(self.k))

    def log_likelihood(self, residuals: np.ndarray, rows: int | None = None) -> np.ndarray:
        """Σ_i log N(δ_ik; 0, σ²), z² clipped, for residuals [rows (default K), n] (σ fitted first)."""
        residuals = np.asarray(residuals, dtype=np.float64)
        rows = self.k if rows is None else rows
        if residuals.ndim != 2 or residuals.shape[0] != rows:
            raise ValueError(f"residuals must be [{rows}, n], got shape {residuals.shape}")
        # median of δ² / 0.455 (the χ²₁ median) estimates σ² without the pull of outliers
        best = float((np.median(residuals**2, axis=1) / CHI2_1_MEDIAN).min())
        self.sigma2 = (
            best
            if math.isnan(self.sigma2)
            else (self.sigma_decay * self.sigma2 + (1 - self.sigma_decay) * best)
        )
        self.sigma2 = max(self.sigma2, 1e-8)
        z2 = np.minimum(residuals**2 / self.sigma2, self.outlier_z**2)
        return (-0.5 * z2 - 0.5 * math.log(2 * math.pi * self.sigma2)).sum(axis=1)

    def update(self, residuals: np.ndarray, weight: float = 1.0, neutral: int | None = None) -> np.ndarray:
        """Fold in the evidence of residuals [K, n] (one step or a whole episode), counted `weight`
        times; returns β. With `neutral`, that candidate has no residuals (rows: the K − 1 others in
        order): its likelihood is the others' mixture under the posterior, log Σ_{k≠i} p_k L_k / Σ_{k≠i}
        p_k, which leaves its posterior mass where it was (exactly at T = 1, within `max_log_odds`)
        while the others move among themselves."""
        residuals = np.asarray(residuals, dtype=np.float64)
        loglik = self.log_likelihood(residuals, self.k - (neutral is not None))
        relative = np.maximum(loglik - loglik.max(), -self.episode_cap * residuals.shape[1] / self.n_ref)
        relative = weight * relative
        if neutral is not None:
            if not 0 <= neutral < self.k:
                raise ValueError(f"neutral candidate {neutral} outside 0..{self.k - 1}")
            others = np.delete(self.log_posterior, neutral)
            mixture = np.logaddexp.reduce(relative + others) - np.logaddexp.reduce(others)
            relative = np.insert(relative, neutral, mixture)
        return self.add_log_likelihood(relative)

    def add_log_likelihood(self, log_likelihood: np.ndarray) -> np.ndarray:
        """Fold in log P(observation | member k) for every k (any observation: TD residuals, an
        episode's outcome), at temperature T and within `max_log_odds`; returns β."""
        log_likelihood = np.asarray(log_likelihood, dtype=np.float64)
        if log_likelihood.shape != (self.k,) or not np.isfinite(log_likelihood).all():
            raise ValueError(f"log-likelihood must be {self.k} finite numbers, got {log_likelihood!r}")
        posterior = self.log_posterior + log_likelihood / self.temperature
        posterior = np.maximum(posterior, posterior.max() - self.max_log_odds)
        self.log_posterior = posterior - np.logaddexp.reduce(posterior)
        return self.beta

    def sample(self, rng: np.random.Generator) -> int:
        """Thompson sampling: a member drawn with probability β."""
        return int(rng.choice(self.k, p=self.beta))

    def state_dict(self) -> dict:
        return {"log_posterior": self.log_posterior.tolist(), "sigma2": self.sigma2}

    def load_state_dict(self, state: dict) -> None:
        self.log_posterior = np.asarray(state["log_posterior"], dtype=np.float64)
        self.sigma2 = float(state["sigma2"])
