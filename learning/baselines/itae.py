"""The self-model baseline in the style of Intelligent Trial and Error (Cully et al. 2015).

Offline: a MAP-Elites archive (pyribs) over joint configurations of the healthy arm; behaviour =
the hand's (x, y) over the table, performance = low joint-angle variance (Cully's choice) with the
hand at grasp height, pointing down and clear of collisions. Online: a GP (Matérn 5/2, noise 0.03 —
Cully's values; its length scale, Cully's 0.1 in normalised behaviour space, fitted to the trials by
marginal likelihood here: see ITAEConfig) learns where the damaged arm
really puts the hand for each elite; the next trial is the elite with the best UCB (κ = 0.3) for
the episode's target. One trial = one episode on the faulted plant.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from ribs.archives import GridArchive
from ribs.emitters import GaussianEmitter
from ribs.schedulers import Scheduler
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import Matern
from tqdm import tqdm

from bpm_control.learning.common.episodes import episode_record
from bpm_control.learning.common.seeds import training_episode_seed
from bpm_control.learning.tasks.layout import OBS
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.learning.tasks.success import GRASP_HEIGHT, orientation_error
from bpm_control.models import GRIPPER, HOME, Arm
from bpm_control.models.scene import WORKSPACE_X, WORKSPACE_Y

HEIGHT_PENALTY = 50.0  # per metre of hand height off the grasp height
COLLISION_PENALTY = 10.0  # per metre of collision distance below the margin
KEEP_HEIGHT_TOL = 0.01  # m: an elite is kept if its hand is this close to the grasp height ...
KEEP_ANGLE_DEG = 15.0  # ... and points down within this angle


@dataclass(frozen=True)
class ITAEConfig:
    cells: tuple[int, int] = (24, 24)
    iterations: int = 400
    batch_size: int = 64
    sigma0: float = 0.15
    length_scale: float = 0.1
    # None: the length scale stays `length_scale` (Cully's fixed prior); (lo, hi): fitted to the trials
    # by maximum marginal likelihood within these bounds after each one
    length_scale_bounds: tuple[float, float] | None = (0.05, 2.0)
    noise: float = 0.03
    kappa: float = 0.3
    margin: float = 0.015
    map_seed: int = 0  # the map is built once from the healthy model; a run's own seed orders its trials


@dataclass
class BehaviourMap:
    joints: np.ndarray  # elites' configurations (n × 8)
    behaviour: np.ndarray  # normalised (x, y) in [0, 1]² (n × 2)
    hand: np.ndarray  # the hand position the healthy model predicts (n × 3)


def _score(arm: Arm, q_arm: np.ndarray, margin: float) -> tuple[float, np.ndarray]:
    q = np.r_[q_arm, HOME[GRIPPER]]
    p, quat = arm.ee_pose(q)
    penalty = HEIGHT_PENALTY * abs(p[2] - GRASP_HEIGHT) + orientation_error(quat)
    penalty += COLLISION_PENALTY * max(0.0, margin - float(arm.collision_distances(q).min()))
    return -(float(np.var(q_arm)) + penalty), p


@lru_cache(maxsize=4)
def build_map(config: ITAEConfig = ITAEConfig()) -> BehaviourMap:
    """Run MAP-Elites on the healthy model (seeded; a few seconds) and keep the feasible elites."""
    arm = Arm.default()
    ranges = [WORKSPACE_X, WORKSPACE_Y]
    archive = GridArchive(solution_dim=7, dims=list(config.cells), ranges=ranges, seed=config.map_seed)
    emitter = GaussianEmitter(
        archive,
        sigma=config.sigma0,
        x0=HOME[:7],
        batch_size=config.batch_size,
        bounds=list(zip(arm.lower[:7], arm.upper[:7])),
        seed=config.map_seed,
    )
    scheduler = Scheduler(archive, [emitter])
    for _ in range(config.iterations):
        solutions = scheduler.ask()
        scores, hands = zip(*(_score(arm, s, config.margin) for s in solutions))
        scheduler.tell(np.array(scores), np.array(hands)[:, :2])
    data = archive.data()
    keep = []
    for _k, q_arm in enumerate(data["solution"]):
        q = np.r_[q_arm, HOME[GRIPPER]]
        p, quat = arm.ee_pose(q)
        if abs(p[2] - GRASP_HEIGHT) < KEEP_HEIGHT_TOL and orientation_error(quat) < np.radians(
            KEEP_ANGLE_DEG
        ):
            keep.append((q, p))
    joints = np.array([q for q, _ in keep])
    hands = np.array([p for _, p in keep])
    lo, hi = np.array([r[0] for r in ranges]), np.array([r[1] for r in ranges])
    return BehaviourMap(joints, (hands[:, :2] - lo) / (hi - lo), hands)


class ITAE:
    """Online trial-and-error over the behaviour map with a GP on the hand's displacement."""

    def __init__(self, config: ITAEConfig = ITAEConfig(), seed: int = 0) -> None:
        self.config = config
        self.map = build_map(config)
        self.seed = seed
        self.tried: list[int] = []
        self.observed: list[np.ndarray] = []  # actual − predicted hand position per trial
        self.gp: GaussianProcessRegressor | None = None
        self.episodes: list[dict] = []

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """Predicted hand positions of all elites on the damaged arm, and their std."""
        if self.gp is None:
            return self.map.hand.copy(), np.full(len(self.map.hand), self.config.noise + 1.0)
        mean, std = self.gp.predict(self.map.behaviour, return_std=True)
        std = std.mean(axis=1) if std.ndim == 2 else std
        return self.map.hand + mean, std

    def choose(self, target: np.ndarray, kappa: float | None = None) -> int:
        hand, std = self.predict()
        kappa = self.config.kappa if kappa is None else kappa
        return int(np.argmax(-np.linalg.norm(hand - target, axis=1) + kappa * std))

    def tell(self, elite: int, actual_hand: np.ndarray) -> None:
        self.tried.append(elite)
        self.observed.append(actual_hand - self.map.hand[elite])
        c = self.config
        if c.length_scale_bounds is None:
            kernel, optimizer = Matern(length_scale=c.length_scale, nu=2.5), None
        else:
            kernel, optimizer = (
                Matern(length_scale=c.length_scale, length_scale_bounds=c.length_scale_bounds, nu=2.5),
                "fmin_l_bfgs_b",
            )
        self.gp = GaussianProcessRegressor(kernel, alpha=c.noise**2, optimizer=optimizer, normalize_y=False)
        with warnings.catch_warnings():  # a fit at a bound is an answer here (see length_scale_bounds)
            warnings.simplefilter("ignore", ConvergenceWarning)
            self.gp.fit(self.map.behaviour[self.tried], np.array(self.observed))

    def run_trial(self, env: ReachEnv, elite: int, obs: np.ndarray) -> tuple[dict, np.ndarray]:
        """Drive the joints to the elite's configuration for one episode; returns (info, final obs)."""
        q_goal = self.map.joints[elite]
        done, info = False, {}
        while not done:
            action = np.clip((q_goal - OBS.joints(obs)) / env.action_scale, -1.0, 1.0)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        return info, obs

    def learn(self, env: ReachEnv, episodes: int, progress: bool = True) -> list[dict]:
        """`episodes` trials, each on that episode's target (stopping a target's trials at success)."""
        for _ in tqdm(range(episodes), disable=not progress, desc="itae", unit="trial"):
            k = len(self.episodes)
            obs, _ = env.reset(seed=training_episode_seed(self.seed, k))
            elite = self.choose(env.target)
            info, obs = self.run_trial(env, elite, obs)
            self.tell(elite, OBS.hand_position(obs))
            # an IT&E trial is scored by where the hand ends: its "return" is −(final position error)
            self.episodes.append(episode_record(k, -info["position_error_m"], info, elite=elite))
        return self.episodes

    def policy(self, env: ReachEnv):
        """A greedy per-episode policy for evaluation: the elite the GP thinks lands closest."""
        state = {"target": None, "goal": None}

        def act(obs: np.ndarray) -> np.ndarray:
            target = OBS.target_position(obs)
            if state["target"] is None or not np.allclose(state["target"], target):
                state["target"], state["goal"] = target, self.map.joints[self.choose(target, kappa=0.0)]
            return np.clip((state["goal"] - OBS.joints(obs)) / env.action_scale, -1.0, 1.0)

        return act
