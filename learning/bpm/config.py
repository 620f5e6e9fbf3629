"""Every choice of BPM, one field each, with what it does. The measurements behind the defaults
are in docs/experiments.md, under the field's name."""

from __future__ import annotations

from dataclasses import dataclass

SCHEDULES = ("episode", "step")
REJECTED_VALUES = ("fixed_critic", "unused")
MEMBER_CRITICS = ("learn", "frozen")
OUTCOME_EVIDENCE = ("error", "success", "none")
RHO_CRITICS = ("member", "learner")


@dataclass
class BPMConfig:
    # the filter (Algorithm 1's Picker)
    kappa: float = 0.5  # accept when ρ > κ (the paper writes β for it too)
    filter: bool = True  # False: every proposal accepted (BPM without filter)
    # which critic values the proposal in ρ: "member" — its own critic (Algorithm 1: Q_φ̂(s, π_φ̂(s))
    # against Q_θ(s, π_θ(s))); "learner" — the learner's critic values both actions (one critic, one
    # scale, trained on this arm only; σ_θ for both)
    rho_critic: str = "member"
    initial_sigma: float = 1.0  # σ of a critic before any of its TD residuals were seen (ρ's first episode)
    # the confidence β (eq. 2) and Thompson sampling
    temperature: float = 1.0  # T: evidence (log-likelihoods summed over transitions) counts 1/T
    episode_cap: float = 4.0  # nats: the most one episode can move a log-odds
    beta_floor: float = 0.02  # β mixed with uniform by this much: it never collapses
    max_log_odds: float = 10.0  # evidence against a member saturates here (a later change can still show)
    outlier_z: float = 3.0  # standardised TD residuals clipped here in the likelihood
    sigma_decay: float = 0.9  # per update, the running residual variance keeps this much of its past
    beta_update: str = "episode"  # or "step"
    # n of the bootstrapped targets in β's likelihood (per-episode updates; per step: 1)
    td_steps: int = 10
    # how much the TD residuals count in β against the episode outcomes
    td_evidence_weight: float = 1.0
    thompson: str = "episode"  # φ̂ ~ β drawn per "episode" or per "step"
    # the learner's current policy as a candidate behaviour ("past policy updates as priors"): drawn,
    # it acts alone for the episode; β starts with `learner_belief` of its mass on it
    learner_proposes: bool = True
    learner_belief: float = 0.5
    # the safety layer's fault belief as a candidate (model_candidate.py; the method `bpm-model`):
    # drawn, the fault-aware IK under the estimator's belief reaches for the episode; β starts with
    # `model_belief` on it, judges it by its own critic (model_critic.py) and its outcomes, and BPM
    # deploys it after adaptation when β believes in it most. Off: Algorithm 1 as the paper has it
    model_proposes: bool = False
    model_belief: float = 0.25
    # True: the learner's own episodes bootstrap without Q0 (no proposal was rejected there); False:
    # they count as rejected states
    own_episodes_plain: bool = False
    # episode outcomes as evidence in β (performance.py): "error" — an executed behaviour that suits
    # the arm ends at an exponentially distributed distance from the target with mean
    # `outcome_suited_m`, one that does not with mean `outcome_unsuited_m`; "success" — it succeeds
    # with probability `outcome_suited`, else `outcome_unsuited`; "none"
    outcome_evidence: str = "error"
    outcome_suited: float = 0.9
    outcome_unsuited: float = 0.2
    outcome_suited_m: float = 0.02
    outcome_unsuited_m: float = 0.06
    # member critics (Algorithm 1's ∇L_critic(φ))
    member_critics: str = "learn"  # or "frozen" (the members' critics stay as pretrained: an ablation)
    member_batch_size: int = 64
    member_critic_lr: float = 1e-3
    # the learner's objective
    bias_weight: float = 0.1  # λ, relative to |Q| (the actor loss's own scale)
    rejected_value: str = "fixed_critic"  # V(s) ← Q0 on rejected states, or "unused"
    fixed_critic_weight: float = 0.5  # w0: share of Q0 in a rejected transition's bootstrapped value
    fixed_critic_halflife: float = 5.0  # episodes over which w0 halves (the learner's critic takes over)
    # representations (eq. 3)
    # whether the learner restarts from the prior β picks after `select_after` episodes (β ranks
    # critics by how well they explain the arm's TD targets, which says little about whether their
    # actors suit it; a restart from a poor prior throws π0's competence away)
    restart_from_prior: bool = False
    select_threshold: float = 0.4  # β mass a library prior needs for the learner to restart from it
    select_after: int = 1  # episodes of evidence before the choice (made once)
    # DDPG underneath (the same as the fine-tuning baselines)
    noise_sigma: float = 0.1
    learning_starts: int = 200
    updates_per_step: int = 1
    buffer_size: int = 100_000

    def __post_init__(self) -> None:
        for name, value, allowed in (
            ("beta_update", self.beta_update, SCHEDULES),
            ("thompson", self.thompson, SCHEDULES),
            ("rejected_value", self.rejected_value, REJECTED_VALUES),
            ("member_critics", self.member_critics, MEMBER_CRITICS),
            ("outcome_evidence", self.outcome_evidence, OUTCOME_EVIDENCE),
            ("rho_critic", self.rho_critic, RHO_CRITICS),
        ):
            if value not in allowed:
                raise ValueError(f"BPMConfig.{name}={value!r}; expected one of {', '.join(allowed)}")
        for name in ("initial_sigma", "temperature", "outlier_z"):
            if not getattr(self, name) > 0:
                raise ValueError(f"BPMConfig.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.outcome_unsuited < self.outcome_suited < 1:
            raise ValueError(
                f"BPMConfig needs 0 < outcome_unsuited < outcome_suited < 1, got "
                f"{self.outcome_unsuited}, {self.outcome_suited}"
            )
        if not 0 < self.outcome_suited_m < self.outcome_unsuited_m:
            raise ValueError(
                f"BPMConfig needs 0 < outcome_suited_m < outcome_unsuited_m, got "
                f"{self.outcome_suited_m}, {self.outcome_unsuited_m}"
            )
        if not 0 < self.learner_belief < 1:
            raise ValueError(f"BPMConfig.learner_belief must be in (0, 1), got {self.learner_belief}")
        if (
            self.model_proposes
            and not 0 < self.model_belief < 1 - self.learner_belief * self.learner_proposes
        ):
            raise ValueError(
                f"BPMConfig.model_belief must be in (0, 1 − learner_belief), got {self.model_belief}"
            )
        if not 0 <= self.fixed_critic_weight <= 1:
            raise ValueError(
                f"BPMConfig.fixed_critic_weight must be in [0, 1], got {self.fixed_critic_weight}"
            )
        if self.td_evidence_weight < 0:
            raise ValueError(f"BPMConfig.td_evidence_weight must be ≥ 0, got {self.td_evidence_weight}")
        if self.bias_weight < 0 or self.member_batch_size < 1 or self.select_after < 1 or self.td_steps < 1:
            raise ValueError(
                f"bad BPMConfig: bias_weight={self.bias_weight}, member_batch_size="
                f"{self.member_batch_size}, select_after={self.select_after}, td_steps={self.td_steps}"
            )
