"""Every adaptation method behind one protocol: `learn(env, episodes, progress)` (all its episodes so
far), `policy(env)`, `summary()` (the run record's method-specific part) and `save(path)`.

`BUILDERS` makes one for each name of the METHODS registry (a test checks they are the same names);
the run (`run.py`) knows no method by name.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from bpm_control.learning.baselines.finetune import LibraryFinetune, ddpg_finetune, ddpg_scratch
from bpm_control.learning.baselines.itae import ITAE
from bpm_control.learning.baselines.oracle import Oracle
from bpm_control.learning.bpm import MemberInfo
from bpm_control.learning.bpm.bpm import BPM
from bpm_control.learning.bpm.config import BPMConfig
from bpm_control.learning.bpm.model_candidate import belief_reach
from bpm_control.learning.common.evaluation import evaluate
from bpm_control.learning.common.seeds import training_episode_seed
from bpm_control.learning.ddpg.ddpg import DDPG
from bpm_control.learning.ddpg.shipped import load_pretrained
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.models import FaultSet

Policy = Callable[[np.ndarray], np.ndarray]


class Adapter(Protocol):
    fixed: bool  # a policy that does not adapt: it scores the same at every checkpoint

    def learn(self, env: ReachEnv, episodes: int, progress: bool) -> list[dict]: ...

    def policy(self, env: ReachEnv) -> Policy: ...

    def summary(self) -> dict: ...  # with "deployed": what `policy` hands to the evaluation

    def save(self, path: str | Path) -> None: ...


def _no_policy_file(name: str) -> None:
    raise ValueError(f"--save-policy: method {name!r} has no DDPG policy to save")


@dataclass
class FixedPolicy:
    """A policy that does not adapt (π0, the model, the oracle): its "adaptation" episodes are plain
    episodes on the learners' training targets."""

    name: str
    make_policy: Callable[[ReachEnv], Policy]
    seed: int
    records: list[dict] = field(default_factory=list)
    fixed: bool = True

    def learn(self, env: ReachEnv, episodes: int, progress: bool) -> list[dict]:
        if episodes:
            trial = evaluate(
                self.make_policy(env),
                env,
                episodes,
                first=len(self.records),
                reset_seed=lambda k: training_episode_seed(self.seed, k),
            )
            self.records += trial["episodes"]
        return self.records

    def policy(self, env: ReachEnv) -> Policy:
        return self.make_policy(env)

    def summary(self) -> dict:
        return {"deployed": self.name}

    def save(self, path: str | Path) -> None:
        _no_policy_file(self.name)


@dataclass
class DDPGAdapter:
    """DDPG fine-tuning π0, or from scratch."""

    agent: DDPG
    fixed: bool = False

    def learn(self, env: ReachEnv, episodes: int, progress: bool) -> list[dict]:
        if episodes:
            self.agent.learn(env, episodes=episodes, progress=progress)
        return self.agent.state.episodes

    def policy(self, env: ReachEnv) -> Policy:
        return self.agent.act

    def summary(self) -> dict:
        return {"deployed": "learner"}

    def save(self, path: str | Path) -> None:
        self.agent.save(path, with_buffer=False)


class _EpisodeLearner:
    """An agent with `learn(env, episodes, progress=...)` (BPM, library fine-tuning, IT&E)."""

    agent: Any
    fixed = False

    def learn(self, env: ReachEnv, episodes: int, progress: bool) -> list[dict]:
        if episodes:
            self.agent.learn(env, episodes, progress=progress)
        return self.records()

    def records(self) -> list[dict]:
        """The agent's episode records (BPM and IT&E keep them as `episodes`)."""
        return self.agent.episodes

    def policy(self, env: ReachEnv) -> Policy:
        return self.agent.policy(env)


@dataclass
class BPMAdapter(_EpisodeLearner):
    """Bayesian Policy Morphing (with or without its filter)."""

    agent: BPM

    def summary(self) -> dict:
        a = self.agent
        return {
            "deployed": "model" if a.deploys_model else "learner",
            "bpm": {
                "members": a.member_names,
                "learner_prior": a.member_names[a.learner_prior],
                "accept_rate": [e["accept_rate"] for e in a.episodes],
                "proposer": [a.member_names[e["proposer"]] for e in a.episodes],
                "beta": [e["beta"] for e in a.episodes],
            },
        }

    def save(self, path: str | Path) -> None:
        self.agent.learner.save(path, with_buffer=False)


@dataclass
class LibraryFinetuneAdapter(_EpisodeLearner):
    """DDPG fine-tuning the library prior its first episode selects."""

    agent: LibraryFinetune

    def records(self) -> list[dict]:
        return self.agent.learner.state.episodes

    def policy(self, env: ReachEnv) -> Policy:
        return self.agent.act

    def summary(self) -> dict:
        a = self.agent
        return {
            "deployed": "learner",
            "selected_prior": None if a.selected is None else a.ensemble.infos[a.selected].name,
        }

    def save(self, path: str | Path) -> None:
        self.agent.learner.save(path, with_buffer=False)


@dataclass
class ITAEAdapter(_EpisodeLearner):
    """Intelligent Trial and Error."""

    agent: ITAE

    def summary(self) -> dict:
        return {"deployed": "itae"}

    def save(self, path: str | Path) -> None:
        _no_policy_file("itae")


@dataclass
class BuildArgs:
    """What a method may be built from: the fault, the seed, π0 (loaded on first use), the library
    members it may draw on (leave-one-out applied) and BPM's settings."""

    faults: FaultSet
    seed: int
    prior: DDPG | None
    members: list[Any]
    infos: list[MemberInfo]
    bpm_config: BPMConfig | None

    def pi0(self) -> DDPG:
        if self.prior is None:
            self.prior = load_pretrained()
        return self.prior


def _bpm(filtered: bool, model: bool) -> Callable[[BuildArgs], Adapter]:
    def build(a: BuildArgs) -> Adapter:
        config = replace(a.bpm_config or BPMConfig(), filter=filtered, model_proposes=model)
        return BPMAdapter(BPM(a.pi0(), config, seed=a.seed, library=a.members, library_infos=a.infos))

    return build


def _pi0(a: BuildArgs) -> Adapter:
    prior = a.pi0()
    return FixedPolicy("pi0", lambda env: prior.act, a.seed)


BUILDERS: dict[str, Callable[[BuildArgs], Adapter]] = {
    "bpm": _bpm(True, False),
    "bpm-model": _bpm(True, True),
    "bpm-nofilter": _bpm(False, False),
    "ddpg-finetune": lambda a: DDPGAdapter(ddpg_finetune(a.pi0(), a.seed)),
    "ddpg-finetune-library": lambda a: LibraryFinetuneAdapter(
        LibraryFinetune(a.pi0(), a.members, a.infos, a.bpm_config, a.seed)
    ),
    "ddpg-scratch": lambda a: DDPGAdapter(ddpg_scratch(a.pi0().obs_dim, a.pi0().act_dim, a.seed)),
    "itae": lambda a: ITAEAdapter(ITAE(seed=a.seed)),
    "model": lambda a: FixedPolicy("model", belief_reach, a.seed),
    "oracle": lambda a: FixedPolicy("oracle", lambda env: Oracle(env), a.seed),
    "pi0": _pi0,
}
