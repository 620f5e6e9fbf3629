"""One adaptation run (the report's run object): a method, a fault, N episodes, then a fresh evaluation."""
from __future__ import annotations

from bpm_control.campaign.methods import check_method
from bpm_control.learning.baselines.finetune import ddpg_finetune, ddpg_scratch
from bpm_control.learning.baselines.itae import ITAE
from bpm_control.learning.baselines.oracle import Oracle
from bpm_control.learning.bpm.bpm import BPM, BPMConfig
from bpm_control.learning.common.episodes import summary_records
from bpm_control.learning.common.evaluation import evaluate
from bpm_control.learning.common.seeds import ORACLE_TRIAL_OFFSET
from bpm_control.learning.ddpg.ddpg import DDPG
from bpm_control.learning.ddpg.shipped import load_pretrained
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.models import FaultSet


def episodes_to_success(records: list[dict]) -> int | None:
    """1-based index of the first successful adaptation episode (None if none succeeded)."""
    for i, r in enumerate(records):
        if r["success"]:
            return i + 1
    return None


def run_adaptation(method: str, faults: FaultSet, episodes: int, seed: int = 0, eval_episodes: int = 20,
                   prior: DDPG | None = None, progress: bool = True, library: list[DDPG] | None = None) -> dict:
    """Adapt `method` to `faults` for `episodes` episodes, then evaluate greedily on fresh targets."""
    check_method(method)
    if episodes < 0:
        raise ValueError(f"episodes must be ≥ 0, got {episodes}")
    env = ReachEnv(faults=faults, seed=seed)
    if method == "oracle":
        oracle = Oracle(env)
        trial = evaluate(oracle, env, episodes, seed=seed + ORACLE_TRIAL_OFFSET) if episodes else {"episodes": []}
        records, policy = trial["episodes"], oracle
    elif method == "itae":
        itae = ITAE(seed=seed)
        records = itae.learn(env, episodes, progress=progress)
        policy = None
    else:
        prior = prior or load_pretrained()
        if method in ("bpm", "bpm-nofilter"):
            agent = BPM(prior, BPMConfig(filter=method == "bpm"), seed=seed, library=library or ())
            records = agent.learn(env, episodes, progress=progress)
            policy = agent.act
        else:
            learner = ddpg_finetune(prior, seed) if method == "ddpg-finetune" else ddpg_scratch(prior.obs_dim, prior.act_dim, seed)
            if episodes:
                learner.learn(env, episodes=episodes, progress=progress)
            records, policy = learner.state.episodes, learner.act
    eval_env = ReachEnv(faults=faults)
    if method == "itae":
        policy = itae.policy(eval_env)
    elif method == "oracle":
        policy = Oracle(eval_env)
    final = evaluate(policy, eval_env, eval_episodes, seed=seed)
    return {
        "method": method,
        "mode": "+".join(sorted({f.mode for f in faults})) or "none",
        "degree": len(faults),
        "joints": faults.joints,
        "faults": str(faults),
        "seed": seed,
        "episodes": summary_records(records),
        "eval_success_rate": final["success_rate"],
        "eval_median_position_error_m": final["median_position_error_m"],
        "eval_self_contacts": final["self_contacts"],
        "eval_table_contacts": final["table_contacts"],
        "episodes_to_success": episodes_to_success(records),
        "prior": "library" if library else "healthy",
    }
