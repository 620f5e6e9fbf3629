"""The adaptation methods, in one registry: the CLI's choices, the report schema's enum and the
campaign's plan all come from here."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    name: str
    description: str
    loads_prior: bool  # needs the shipped π0 (to start from, or for its observation / action sizes)
    uses_library: bool = False  # draws on the prior library (its pretraining counts in the cost)
    learns_ddpg: bool = False  # ends with a DDPG policy (what `adapt --save-policy` writes)
    told_faults: bool = False  # its safety layer plans with the plant's true faults (the oracle's envs)


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "bpm",
            "Bayesian Policy Morphing (the paper's Algorithm 1): π0 + library priors and the learner, "
            "learning critics, filter",
            True,
            True,
            True,
        ),
        Method(
            "bpm-model",
            "BPM with the fault estimator's model-based reach as one more candidate (its own critic)",
            True,
            True,
            True,
        ),
        Method("bpm-nofilter", "BPM accepting every proposal (the paper's ablation)", True, True, True),
        Method("ddpg-finetune", "DDPG (+ hindsight goals) continuing from π0", True, False, True),
        Method(
            "ddpg-finetune-library",
            "DDPG fine-tuning the library prior the first episode selects (BPM's eq. 3)",
            True,
            True,
            True,
        ),
        Method("ddpg-scratch", "DDPG from scratch on the faulted arm", True, False, True),
        Method("itae", "Intelligent Trial and Error: MAP-Elites map of the healthy arm + GP", False),
        Method("model", "the model-based reach on the fault estimator's belief alone, no learning", False),
        Method(
            "oracle",
            "told the faults: fault-aware IK, the QP with the true fault model",
            False,
            told_faults=True,
        ),
        Method("pi0", "π0 without adaptation", True),
    )
}
METHOD_NAMES: tuple[str, ...] = tuple(METHODS)
LIBRARY_METHODS: tuple[str, ...] = tuple(m.name for m in METHODS.values() if m.uses_library)
CAMPAIGN_METHODS: tuple[str, ...] = (
    "bpm",
    "bpm-model",
    "model",
    "bpm-nofilter",
    "ddpg-finetune",
    "ddpg-finetune-library",
    "itae",
    "oracle",
    "pi0",
)  # what `evaluate` runs by default
DEFAULT_PRIOR_STEPS = 3_000  # env steps per library prior (≈ 60 episodes from π0)


def check_method(name: str) -> str:
    """`name` if it is a method, else one clear error listing them."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; expected one of {', '.join(METHODS)}")
    return name
