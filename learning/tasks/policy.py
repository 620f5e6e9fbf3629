"""What a task runs: a policy (observation → action), or an agent that deploys one per env.

An agent's `policy(env)` is what it deploys on that env after adaptation (what the campaign
evaluates): BPM's model candidate plans on the env's own fault belief, so it needs the env.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

Policy = Callable[[np.ndarray], np.ndarray]


@runtime_checkable
class Deployable(Protocol):
    """An agent with `policy(env)`: BPM, the campaign's method adapters."""

    def policy(self, env: gym.Env) -> Policy: ...


def policy_on(policy_or_agent: Policy | Deployable, env: gym.Env) -> Policy:
    """The policy to run on `env`: the agent's deployed policy there, or the policy itself."""
    if isinstance(policy_or_agent, Deployable):
        return policy_or_agent.policy(env)
    if not callable(policy_or_agent):
        raise TypeError(
            f"expected a policy (observation → action) or an agent with policy(env), got {policy_or_agent!r}"
        )
    return policy_or_agent
