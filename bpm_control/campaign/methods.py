"""The adaptation methods, in one registry: the CLI's choices, the report schema's enum and the
campaign's plan all come from here."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    name: str
    description: str
    loads_prior: bool  # needs the shipped π0 (to start from, or for its observation / action sizes)


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("bpm", "Bayesian Policy Morphing of π0 (behaviour ensemble, Thompson sampling, filter)", True),
    Method("bpm-nofilter", "BPM accepting every proposal (the paper's ablation)", True),
    Method("ddpg-finetune", "DDPG (+ hindsight goals) continuing from π0", True),
    Method("ddpg-scratch", "DDPG from scratch on the faulted arm", True),
    Method("itae", "Intelligent Trial and Error: MAP-Elites map of the healthy arm + GP", False),
    Method("oracle", "told the faults: fault-aware IK, closed loop on the observed hand", False),
)}
METHOD_NAMES: tuple[str, ...] = tuple(METHODS)


def check_method(name: str) -> str:
    """`name` if it is a method, else one clear error listing them."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; expected one of {', '.join(METHODS)}")
    return name
