"""The reach task as a Gymnasium env: the policy sets joint targets at 20 Hz, the QP layer and DART
run underneath at the inner rate."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from bpm_control.controllers import ControlResult, FaultBelief, QPConfig, QPController
from bpm_control.controllers.config import SERVO_SETTINGS
from bpm_control.estimation.camera import Camera, PoseFrame
from bpm_control.learning.tasks.layout import OBS
from bpm_control.learning.tasks.success import (
    EPISODE_STEPS,
    GRASP_HEIGHT,
    ORIENTATION_WEIGHT,
    SUCCESS_ANGLE_DEG,
    SUCCESS_POSITION_M,
    is_success,
    orientation_error,
    reach_reward,
)
from bpm_control.models import HOME, Actuation, Arm, FaultSet, Measurement, Plant
from bpm_control.models.scene import WORKSPACE_X, WORKSPACE_Y
from bpm_control.sim import DartPlant


@dataclass
class ReachConfig:
    """Task constants; every field is a constructor keyword of ReachEnv."""

    max_steps: int | None = EPISODE_STEPS  # None: no limit of its own (gym.make's TimeLimit truncates)
    policy_dt: float = 0.05
    delta_q_max: float = 0.1  # rad per policy step at |a| = 1 (joints 1..7)
    delta_gripper_max: float = 0.005  # m per policy step for the gripper
    success_position: float = SUCCESS_POSITION_M
    success_angle_deg: float = SUCCESS_ANGLE_DEG  # approach axis from straight down
    orientation_weight: float = ORIENTATION_WEIGHT  # w in r = -(position error + w · orientation error)
    terminate_on_success: bool = True
    workspace_x: tuple[float, float] = WORKSPACE_X
    workspace_y: tuple[float, float] = WORKSPACE_Y
    controller: dict[str, Any] = field(default_factory=dict)  # QPConfig fields


class ReachEnv(gym.Env):
    """Reach a target on the table with the gripper pointing down.

    Observation (21, laid out by `OBS`): encoder angles q (8), the camera's latest EE position (3)
    and quaternion xyzw (4), target position (3), target − EE (3). The same camera frames go to the
    safety layer's fault estimator (`camera`: the default Camera if None). Action (8) in [-1, 1]:
    joint-angle increments, q* = q + a·Δq_max.
    Faults: ``reset(options={"faults": "frozen:2"})`` (a FaultSet or a spec string); they persist
    over later resets until other faults are given (``"none"`` heals the arm).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        faults: FaultSet | str | None = None,
        seed: int | None = None,
        arm: Arm | None = None,
        with_object: bool = False,
        plant: str | Plant = "dart",
        render_mode: str | None = None,
        fault_model: Callable[[Plant], Any] | None = None,
        camera: Camera | None = None,
        **config: Any,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode={render_mode!r}; expected one of {self.metadata['render_modes']} or None"
            )
        self.render_mode = render_mode
        self.render_caption: str | None = None  # written on every rendered frame (e.g. "π0, offset:5@45")
        self.config = ReachConfig(**config)
        self.arm = arm if arm is not None else Arm.default()
        self.plant, servo = make_plant(plant, self.arm, with_object, 0 if seed is None else seed)
        self.plant_name = plant if isinstance(plant, str) else type(plant).__name__
        if servo:  # a position-servo plant follows the integrated safe reference, not q + v·dt
            self.config.controller = {**SERVO_SETTINGS, **self.config.controller}
        inner = self.config.policy_dt / self.plant.dt
        if abs(inner - round(inner)) > 1e-9:
            raise ValueError(
                f"policy_dt={self.config.policy_dt} is not a multiple of the plant's dt={self.plant.dt}"
            )
        self.inner_steps = int(round(inner))
        self.qp_config = QPConfig.with_overrides(
            None, self.config.controller
        )  # what the safety layer plans with
        # fault_model(plant): what the safety layer plans with instead of its own fault estimator
        # (the oracle's TrueFaultModel, told the plant's faults); None: the estimator
        self.fault_model = None if fault_model is None else fault_model(self.plant)
        # the one camera: its frames go to the safety layer's estimator and into the observation
        self.camera = camera if camera is not None else Camera()
        self.controller = QPController(
            self.arm,
            dt=self.plant.dt,
            config=self.qp_config,
            estimator="default" if self.fault_model is None else self.fault_model,
            camera=self.camera,
        )
        self._frame: PoseFrame | None = None  # the camera's latest frame (the observation's hand)
        self._new_frame: PoseFrame | None = None  # the frame taken at the last measurement, if any
        self._last_result: ControlResult | None = None
        self.faults = _as_faults(faults)
        n = self.arm.nq
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)
        self.observation_space = gym.spaces.Box(*OBS.bounds(self.arm), dtype=np.float32)
        self.action_scale = np.r_[np.full(n - 1, self.config.delta_q_max), self.config.delta_gripper_max]
        self.target = np.zeros(3)
        self.solve_counts = SolveCounts()
        self._measurement: Measurement | None = None
        self._t = 0
        if seed is not None:
            self.reset(seed=seed)

    # --- gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "faults" in options:
            self.faults = _as_faults(options["faults"])
        if seed is not None and hasattr(self.plant, "reseed"):
            self.plant.reseed(seed)
        try:
            target = np.asarray(options["target"], float) if "target" in options else self.sample_target()
        except (TypeError, ValueError):
            target = np.full(0, np.nan)
        if target.shape != (3,) or not np.isfinite(target).all():
            raise ValueError(
                f"reset option target must be 3 finite coordinates (m), got {options.get('target')!r}"
            )
        low, high = (b[OBS.target] for b in (self.observation_space.low, self.observation_space.high))
        if (target < low).any() or (target > high).any():
            raise ValueError(
                f"reset option target {target.tolist()} is beyond the arm's reach (the box "
                f"{low.round(2).tolist()} .. {high.round(2).tolist()} m)"
            )
        self.target = target
        self._measurement = self.plant.reset(options.get("q0", HOME))
        if getattr(self.plant, "object", None) is not None:  # the object to grasp stands where the target is
            self.plant.place_object(self.target[:2])
        self.plant.inject(self.faults)
        self.controller.reset()
        self.camera.reset()
        self._last_result = None
        self._frame = None
        self._measure(self.plant.step())  # faults due at once take effect, the encoders show them
        self._t = 0
        return self._observation(), self._info(contacts=(0, 0), fallbacks=0, recoveries=0)

    def step(self, action: np.ndarray):
        """One policy period: q* = q + a·Δq_max, tracked by the QP layer on DART at the inner rate."""
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action contains NaN or inf: {a.tolist()}")
        if self._measurement is None:
            raise RuntimeError("call reset() before step()")
        a = np.clip(a, -1.0, 1.0)
        return self.track(
            np.clip(self._measurement.q + a * self.action_scale, self.arm.lower, self.arm.upper)
        )

    def track(self, q_target: np.ndarray):
        """One policy period toward a joint target (what `step` does after scaling the action)."""
        self_contacts = table_contacts = fallbacks = recoveries = 0
        for _ in range(self.inner_steps):
            r = self._last_result = self.controller.solve(self._measurement, q_target, self._new_frame)
            self.plant.apply(r.command)
            self._measure(self.plant.step())
            self_contacts += self._measurement.self_contacts
            table_contacts += self._measurement.table_contacts
            fallbacks += r.fallback
            recoveries += r.status == "recovery"
            self.solve_counts.add(r.status, r.solver_error)
        self._t += 1
        info = self._info((self_contacts, table_contacts), fallbacks, recoveries)
        reward = reach_reward(
            info["position_error_m"], info["orientation_error_rad"], self.config.orientation_weight
        )
        terminated = bool(info["is_success"] and self.config.terminate_on_success)
        truncated = self.config.max_steps is not None and self._t >= self.config.max_steps
        return self._observation(), float(reward), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """render_mode="rgb_array": a picture of the arm (the simulator's link positions where the
        plant has them, else FK of the encoders), the target and the object; faulty joints in red."""
        if self.render_mode != "rgb_array":
            return None
        from bpm_control.learning.tasks.render import render_frame

        skeleton = getattr(self.plant, "skeleton", None)
        if skeleton is not None:  # the physical links, hidden faults and all
            q = skeleton.getPositions()
        else:
            q = np.clip(
                self._measurement.q if self._measurement is not None else HOME, self.arm.lower, self.arm.upper
            )
        points = np.array(
            [[0.0, 0.0, 0.0]] + [self.arm.frame_placement(q, f).translation for f in self._render_frames]
        )
        faulty = np.zeros(self.arm.nq, dtype=bool)
        for j in self.faults.joints:
            faulty[j - 1] = True
        obj = (
            getattr(self.plant, "object_position", None)
            if getattr(self.plant, "object", None) is not None
            else None
        )
        return render_frame(points, self.target, obj, faulty, caption=self.render_caption)

    @property
    def _render_frames(self) -> list[str]:
        names = [f"link{i}" for i in range(1, 8)] + [self.arm.ee_frame]
        return [n for n in names if self.arm.model.existFrame(n)]

    # --- helpers -------------------------------------------------------------------------------
    def sample_target(self) -> np.ndarray:
        x = self.np_random.uniform(*self.config.workspace_x)
        y = self.np_random.uniform(*self.config.workspace_y)
        return np.array([x, y, GRASP_HEIGHT])

    def _measure(self, measurement: Measurement) -> None:
        """Take the plant's measurement, and the camera's frame when one is due."""
        self._measurement = measurement
        self._new_frame = self.camera.observe(measurement)
        if self._new_frame is not None:
            self._frame = self._new_frame

    def observed_hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(position, quaternion xyzw) as the camera last saw the hand (the observation's, and the
        same frames the estimator weighs), or FK of the encoders before any frame or without a pose
        sensor."""
        if self._frame is not None:
            return self._frame.position, self._frame.quaternion
        return self.arm.ee_pose(self._measurement.q)

    def hand_pose(self) -> tuple[np.ndarray, np.ndarray, str]:
        """(position, quaternion xyzw, source): the plant's pose measurement (the simulator's truth,
        the real arm's tracker), what success and reward are judged on; or where FK of the encoders
        puts the hand on a plant without one (blind to hidden offsets)."""
        if self._measurement.ee_pose is not None:
            p, quat = self._measurement.ee_pose
            return np.asarray(p), np.asarray(quat), "measured"
        p, quat = self.arm.ee_pose(self._measurement.q)
        return p, quat, "encoder_fk"

    def _observation(self) -> np.ndarray:
        p, quat = self.observed_hand_pose()
        return OBS.build(self._measurement.q, p, quat, self.target)

    @property
    def last_measurement(self) -> Measurement | None:
        """What the plant reported at the end of the last period (None before the first reset)."""
        return self._measurement

    @property
    def fault_belief(self) -> FaultBelief | None:
        """The fault belief the safety layer planned the last inner step with (None before the first
        step of an episode, or when it plans blind): the same object as `info["fault_belief"]`."""
        return None if self._last_result is None else self._last_result.belief

    def declare_frozen(self, joints: list[int]) -> None:
        """Tell the safety layer that these joints (1..7) are locked (what a told method knows)."""
        self.controller.declare_frozen(joints)

    def use_grasp_mode(self, disturbance_observer_hz: float) -> None:
        """The safety layer's grasp mode for the rest of the episode: the gripper servo drives the
        jaws with its force, and a disturbance observer at this bandwidth holds the squeeze."""
        self.controller.use_grasp_mode(disturbance_observer_hz)

    def _info(self, contacts: tuple[int, int], fallbacks: int, recoveries: int) -> dict:
        p, quat, source = self.hand_pose()
        pos_err = float(np.linalg.norm(p - self.target))
        ang_err = orientation_error(quat)
        r = self._last_result
        return {
            "position_error_m": pos_err,
            "orientation_error_rad": ang_err,
            "is_success": self._is_success(pos_err, ang_err),
            "self_contacts": contacts[0],
            "table_contacts": contacts[1],
            "controller_fallbacks": fallbacks,
            "controller_recoveries": recoveries,
            "active_constraints": [] if r is None else r.active_constraints,
            "hidden_fault": False if r is None else bool(r.hidden_fault),
            "fault_belief": self.fault_belief,  # what the safety layer believes (never the injected faults)
            "plant": self.plant_name,
            "hand_pose_source": source,  # "encoder_fk": no pose sensor, offsets are invisible to the task
        }

    def _is_success(self, position_error: float, angle_error: float) -> bool:
        return is_success(
            position_error, angle_error, self.config.success_position, self.config.success_angle_deg
        )

    def relabel(
        self, obs: np.ndarray, next_obs: np.ndarray, goal: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float, bool]:
        """The same transition with another target (hindsight relabelling): obs', next_obs', r, terminated."""
        obs, next_obs = OBS.with_target(obs, goal), OBS.with_target(next_obs, goal)
        pos_err = float(np.linalg.norm(OBS.hand_position(next_obs) - goal))
        ang_err = orientation_error(OBS.hand_quaternion(next_obs))
        reward = reach_reward(pos_err, ang_err, self.config.orientation_weight)
        return (
            obs,
            next_obs,
            reward,
            bool(self._is_success(pos_err, ang_err) and self.config.terminate_on_success),
        )

    @staticmethod
    def achieved_goal(obs: np.ndarray) -> np.ndarray:
        """The end-effector position in an observation."""
        return obs[OBS.hand].copy()


@dataclass
class SolveCounts:
    """The controller steps this env has run since it was made, by outcome: what a run record
    reports so that a failing backend is seen as such."""

    steps: int = 0
    recoveries: int = 0
    brakes: int = 0
    solver_errors: int = 0
    first_solver_error: str | None = None

    def add(self, status: str, solver_error: str | None) -> None:
        self.steps += 1
        self.recoveries += status == "recovery"
        self.brakes += status in ("brake", "solver_error")
        if solver_error is not None:
            self.solver_errors += 1
            self.first_solver_error = self.first_solver_error or solver_error

    def merged(self, other: SolveCounts) -> SolveCounts:
        return SolveCounts(
            self.steps + other.steps,
            self.recoveries + other.recoveries,
            self.brakes + other.brakes,
            self.solver_errors + other.solver_errors,
            self.first_solver_error or other.first_solver_error,
        )


PLANTS = ("dart", "dart-servo")  # by name; any object with the Plant protocol works too


def make_plant(plant: str | Plant, arm: Arm, with_object: bool, seed: int) -> tuple[Plant, bool]:
    """(the plant, whether it is driven by position servos) for a name or a Plant object."""
    if isinstance(plant, str):
        if plant not in PLANTS:
            raise ValueError(
                f"unknown plant {plant!r}; expected one of {', '.join(PLANTS)} or a Plant object"
            )
        actuation = Actuation.SERVO if plant == "dart-servo" else Actuation.TORQUE
        return DartPlant(
            arm, with_object=with_object, seed=seed, actuation=actuation
        ), actuation is Actuation.SERVO
    for name in ("reset", "apply", "step", "inject", "close"):
        if not callable(getattr(plant, name, None)):
            raise ValueError(f"plant {type(plant).__name__} has no {name}() (the Plant protocol)")
    return plant, Actuation.parse(getattr(plant, "actuation", Actuation.SERVO)) is Actuation.SERVO


def _as_faults(faults: FaultSet | str | None) -> FaultSet:
    if faults is None:
        return FaultSet()
    if isinstance(faults, FaultSet):
        return faults
    if isinstance(faults, str):
        return FaultSet.parse(faults)
    raise ValueError(f"faults must be a FaultSet or a spec string, got {faults!r}")
