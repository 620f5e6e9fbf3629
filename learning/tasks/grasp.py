"""Reach, close the gripper on the object and lift it, in DART (the demo's last act).

The policy brings the hand over the object (a target 8 cm above the grasp point: coming in at a
slant at grasp height knocks the object over, and from 5 cm the reach's dip brought the fixed jaw
onto the object's top). Then, with the camera's view of the hand, the
object's pose as the simulator has it (there is no object-perception model: on the real arm a
camera would supply it) and the controller's belief about the faults (never the injected ones):

1. transit: fault-aware IK picks a posture whose straight descent keeps the links clear (the
   learned reach may end on a branch whose shoulder meets the base first); the arm rises and goes
   over to it in joint space, the QP keeping it safe;
2. line up: the jaws' closing axis square to the object's faces, the object just inside the fixed
   jaw (closing then squeezes it there instead of shoving it across, which tips a tall object);
3. descend straight down, the redundant joints near the chosen branch and away from other links;
4. close: the gripper servo profiles its goal at the jaw's speed and squeezes with its force once
   blocked; the QP's disturbance observer holds the light wrist against the squeeze's couple;
5. lift and hold. Lifted: the object is at least `LIFTED` above where it stood after `HOLD_S`.

Frozen joints stay still from the transit on. An imprecise joint lands each new goal up to its
bound away: it takes part in the line-up (high above the object, where a landing only moves the
hand; the model follows each landing the belief sees), then stays still on the goal it last landed
on for the descent, the close and the lift, on a branch planned again for where it now sits.
"""

from __future__ import annotations

import numpy as np

from bpm_control.learning.tasks.layout import OBS
from bpm_control.learning.tasks.policy import Deployable, Policy, policy_on
from bpm_control.learning.tasks.reach_env import ReachEnv
from bpm_control.models import GRIPPER, HOME, FaultSet
from bpm_control.models.faults import Fault
from bpm_control.models.scene import OBJECT

PRE_GRASP_HEIGHT = 0.08  # above the grasp point
GRASP_DEPTH = (
    0.03  # hand height when closing: the jaws (1 cm past the hand point) cover the object's lower part
)
FIXED_JAW_FACE = -0.020  # inner face of the fixed jaw along the hand's x axis (see the URDF generator)
CLEARANCE = 0.003  # between the fixed jaw and the object when lined up
JAW_STOP_CLEARANCE = 0.002  # open the jaw this short of its mechanical stop (a servo held against the
# stop fights the limit constraint, and the jittering jaw shakes the wrist)
LINE_UP_MAX_STEPS = 40  # policy periods at most turning and lining up over the object at pre-grasp height
LINED_UP = (0.001, np.radians(1.0))  # ... until the hand is this close (m) and this square (rad)
DESCENT_STEP = 0.004  # m per policy period straight down (slow enough for the tracking to keep lined up)
CLOSE_STEPS = 14  # policy periods closing the jaws
CLOSE_RAMP_STEPS = 10  # ... the jaw set-point going from open to closed over these
DOWN = np.array([0.0, 0.0, -1.0])
TRANSIT_HEIGHT = 0.05  # m above the pre-grasp point: where the arm changes posture
TRANSIT_STEPS = 16  # policy periods: RISE_STEPS rising, the rest going over to the chosen posture
RISE_STEPS = 3
IK_STARTS = 6  # seeded perturbed IK starts besides the current posture and HOME
IK_START_SPREAD = 0.4  # rad: their spread around the current posture
IK_DOWN_WEIGHT = 0.05  # the IK's weight on pointing the hand straight down
IK_TOLERANCE = 0.003  # m
POSTURE_GAIN = 0.5  # null-space pull toward the chosen branch, per policy period
HAND_GAIN = 0.5  # of the hand's error the camera shows, corrected in one policy period (a whole
# step, with the camera's frame of latency in the loop, rang at 3 Hz while holding the object)
CLEARANCE_WANTED = 0.03  # m: link distances the chosen posture keeps (and the null space strives for)
OBSERVER_HZ = 10.0  # the joint-torque disturbance observer while grasping (contact loads on the wrist)
LIFT = 0.08  # m the hand rises
LIFT_STEPS = 10  # ... over these periods
HOLD_S = 1.0  # s held up at the end
LIFTED = 0.05  # m: the object must have risen at least this much after the hold


def grasp_rotation(hand_rotation: np.ndarray, object_rotation: np.ndarray) -> np.ndarray:
    """Hand pointing straight down, its closing axis (x) along the object's face normal nearest to
    where it points now (the object is square in plan: four choices, the smallest turn)."""
    normals = [s * object_rotation[:, k] for k in (0, 1) for s in (1.0, -1.0)]
    normals = [np.r_[n[:2], 0.0] / max(np.linalg.norm(n[:2]), 1e-9) for n in normals]
    x = max(normals, key=lambda n: float(n @ hand_rotation[:, 0]))
    z = np.array([0.0, 0.0, -1.0])
    return np.column_stack([x, np.cross(z, x), z])


def grasp_posture(
    arm,
    above: np.ndarray,
    depth: np.ndarray,
    faults: FaultSet,
    q_now: np.ndarray,
    seed: int,
    frozen_at: dict[int, float] | None = None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Joint angles with the hand `above` the object whose straight descent to `depth` keeps the
    links clear: fault-aware IK (the believed faults) from the current posture, HOME and a few
    seeded perturbations of the current one; the nearest to the current posture whose worst link
    distance (above and at depth) is at least `CLEARANCE_WANTED`, else the clearest: (above, at
    depth), servo angles. None when the IK reaches neither. `frozen_at`: the angles of frozen
    joints where not at their encoders (by joint)."""
    from bpm_control.controllers.ik import FaultAwareIK

    ik = FaultAwareIK(arm, orientation_weight=IK_DOWN_WEIGHT)
    rng = np.random.default_rng(seed)
    starts = [
        q_now,
        HOME,
        *(
            np.clip(q_now + rng.normal(0.0, IK_START_SPREAD, q_now.shape), arm.lower, arm.upper)
            for _ in range(IK_STARTS)
        ),
    ]
    found = []  # (clearance, joint distance from now, (above, at depth))
    for start in starts:
        q_depth, err_depth = ik.solve(depth, faults, start, frozen_at=frozen_at)
        q_up, err_up = ik.solve(above, faults, q_depth, frozen_at=frozen_at)
        if max(err_depth, err_up) <= IK_TOLERANCE:
            clearance = min(arm.collision_distances(q_depth).min(), arm.collision_distances(q_up).min())
            found.append((float(clearance), float(np.linalg.norm((q_up - q_now)[:-1])), (q_up, q_depth)))
    clear = [f for f in found if f[0] >= CLEARANCE_WANTED]
    if clear:
        return min(clear, key=lambda f: f[1])[2]
    return max(found, key=lambda f: f[0])[2] if found else None


class Grasp:
    """One grasp-and-lift on a reach env whose learned reach has ended over the object."""

    def __init__(self, env: ReachEnv, pre: np.ndarray, seed: int) -> None:
        self.env, self.arm, self.pre, self.seed = env, env.arm, pre, seed
        env.use_grasp_mode(OBSERVER_HZ)  # the gripper servo squeezes, the wrist holds the squeeze
        belief = env.fault_belief
        self.believed = belief.faults() if belief is not None else FaultSet()
        self.frozen = [f.joint for f in self.believed if f.mode == "frozen"]
        self.imprecise = [f.joint for f in self.believed if f.mode == "imprecise"]
        self.locked = self.frozen + self.imprecise  # the joints the grasp holds still now
        # the believed offsets as the grasp starts: once the jaws touch, contact loads make the
        # estimate flicker, and a flickering model would kick the wrist
        self.offsets = belief.model_offset() if belief is not None else np.zeros(self.arm.nq)
        self.open_jaws, self.closed = self.arm.upper[GRIPPER] - JAW_STOP_CLEARANCE, 0.0
        self.inside_fixed_jaw = FIXED_JAW_FACE + OBJECT.size[0] / 2 + CLEARANCE  # object centre, hand x
        self.above = np.r_[env.plant.object_position[:2], pre[2] + TRANSIT_HEIGHT]
        self.postures: tuple[np.ndarray, np.ndarray] | None = None
        self.rotation = np.eye(3)
        self.held = np.zeros(self.arm.nq)

    def track(self, q: np.ndarray) -> np.ndarray:
        """One period toward joint goals q; remembers them (the goals the joints last landed on)."""
        self.sent = np.array(q, dtype=float)
        return self.env.track(q)[0]

    def model_q(self, obs: np.ndarray) -> np.ndarray:
        """The joint angles as the grasp models them (encoders + the believed offsets)."""
        return OBS.joints(obs) + self.offsets

    # --- the phases ------------------------------------------------------------------------------
    def transit(self, obs: np.ndarray) -> np.ndarray:
        arm, env = self.arm, self.env
        self.sent = OBS.joints(obs)
        depth = np.r_[env.plant.object_position[:2], GRASP_DEPTH]
        self.postures = grasp_posture(arm, self.above, depth, self.believed, OBS.joints(obs), self.seed)
        if self.postures is not None:
            q_above = self.postures[0].copy()
            q_above[GRIPPER] = self.open_jaws
            rise = np.r_[OBS.hand_position(obs)[:2], self.above[2]]
            for k in range(TRANSIT_STEPS):
                if k < RISE_STEPS:
                    q = OBS.joints(obs) + arm.hand_step(
                        self.model_q(obs), rise - OBS.hand_position(obs), locked=self.locked
                    )
                    q[GRIPPER] = self.open_jaws
                    obs = self.track(np.clip(q, arm.lower, arm.upper))
                else:
                    obs = self.track(q_above)
        self.rotation = grasp_rotation(
            arm.frame_placement(self.model_q(obs)).rotation, env.plant.object_rotation
        )
        # the locked joints' goals from here on: the goals they last landed on (a goal drifting with
        # the encoder under load, or an encoder short of its goal, would be a new goal)
        self.held = self.sent.copy()
        return obs

    def line_up(self, obs: np.ndarray) -> np.ndarray:
        """The imprecise joints take part: each of their goals lands up to the bound away and the
        camera-closed loop corrects it, their steps shrinking below the redraw deadband as the hand
        lines up (held still, an imprecise elbow leaves too few joints to square the jaws). Then they
        are held again, with the offsets of where they landed."""
        self.locked = self.frozen
        for _ in range(LINE_UP_MAX_STEPS):
            if self.imprecise:  # the model follows each landing (no contact yet to make it flicker)
                self.offsets = self.env.fault_belief.model_offset()
            obs = self.move(obs, self.lined_up(self.pre[2]), self.open_jaws)
            distance, angle = self.off_line(obs, self.pre[2])
            if distance <= LINED_UP[0] and angle <= LINED_UP[1]:
                break
        self.locked = self.frozen + self.imprecise
        if self.imprecise:
            self.held = self.sent.copy()
            self.offsets = self.env.fault_belief.model_offset()
            self.replan_branch(obs)
        return obs

    def replan_branch(self, obs: np.ndarray) -> None:
        """The descent's branch again, with the imprecise joints where they landed (the held goal +
        the draw the belief has seen), as if frozen there: the branch chosen with them free may need
        them elsewhere, and the descent would then run a link into its margin."""
        landed = FaultSet([Fault("frozen", f.joint) if f.mode == "imprecise" else f for f in self.believed])
        links = {j: float(self.held[j - 1] + self.offsets[j - 1]) for j in self.imprecise}
        depth = np.r_[self.env.plant.object_position[:2], GRASP_DEPTH]
        above = np.r_[self.lined_up(self.pre[2])[:2], self.pre[2] + TRANSIT_HEIGHT]
        postures = grasp_posture(self.arm, above, depth, landed, OBS.joints(obs), self.seed, frozen_at=links)
        if postures is not None:
            self.postures = postures

    def descend(self, obs: np.ndarray) -> np.ndarray:
        height = self.pre[2]
        while height > GRASP_DEPTH:
            height = max(GRASP_DEPTH, height - DESCENT_STEP)
            obs = self.move(obs, self.lined_up(height), self.open_jaws)
        return self.move(obs, self.lined_up(GRASP_DEPTH), self.open_jaws)

    def close(self, obs: np.ndarray) -> np.ndarray:
        q = OBS.joints(obs)
        held = [j - 1 for j in self.locked]
        q[held] = self.held[held]
        for k in range(CLOSE_STEPS):  # a profiled close: the jaw meets the object gently, then squeezes
            q[GRIPPER] = self.open_jaws + (self.closed - self.open_jaws) * min(
                1.0, (k + 1) / CLOSE_RAMP_STEPS
            )
            obs = self.track(q)
        return obs

    def lift_and_hold(self, obs: np.ndarray) -> np.ndarray:
        hand = OBS.hand_position(obs)
        for k in range(LIFT_STEPS):
            obs = self.move(obs, hand + np.array([0.0, 0.0, LIFT * (k + 1) / LIFT_STEPS]), self.closed)
        for _ in range(int(round(HOLD_S / self.env.config.policy_dt))):
            obs = self.move(obs, hand + np.array([0.0, 0.0, LIFT]), self.closed)
        return obs

    # --- one period ------------------------------------------------------------------------------
    def move(self, obs: np.ndarray, hand_goal: np.ndarray, jaw: float) -> np.ndarray:
        """One period toward a hand position with the jaws square to the object (damped least
        squares), the redundant joints near the chosen branch and away from the other links."""
        arm, qm = self.arm, self.model_q(obs)
        preferred = arm.clearance_step(qm, CLEARANCE_WANTED, gain=10.0) + arm.turn_step(qm, 2, DOWN)
        branch = self.posture(hand_goal[2])
        if branch is not None:
            preferred += POSTURE_GAIN * (branch - OBS.joints(obs))
        held = [j - 1 for j in self.locked]
        preferred[held] = 0.0
        q = OBS.joints(obs) + arm.hand_step(
            qm,
            HAND_GAIN * (hand_goal - OBS.hand_position(obs)),
            locked=self.locked,
            align=(0, self.rotation[:, 0]),
            preferred=preferred,
        )
        q[held] = self.held[held]
        q[GRIPPER] = jaw
        return self.track(np.clip(q, arm.lower, arm.upper))

    def posture(self, height: float) -> np.ndarray | None:
        """The chosen branch at this hand height (between the IK postures above and at depth)."""
        if self.postures is None:
            return None
        w = float(np.clip((self.above[2] - height) / (self.above[2] - GRASP_DEPTH), 0.0, 1.0))
        return (1.0 - w) * self.postures[0] + w * self.postures[1]

    def lined_up(self, height: float) -> np.ndarray:
        """The hand position that puts the object just inside the fixed jaw, at `height`."""
        return np.r_[
            self.env.plant.object_position[:2] - self.inside_fixed_jaw * self.rotation[:2, 0], height
        ]

    def off_line(self, obs: np.ndarray, height: float) -> tuple[float, float]:
        """(m, rad) from the lined-up hand position and the square closing axis."""
        hand = self.arm.frame_placement(self.model_q(obs)).rotation
        return (
            float(np.linalg.norm(self.lined_up(height) - OBS.hand_position(obs))),
            float(np.arccos(np.clip(hand[:, 0] @ self.rotation[:, 0], -1.0, 1.0))),
        )


def grasp_and_lift(policy: Policy | Deployable, faults: FaultSet, seed: int = 0) -> dict:
    """One placement: the learned reach to the pre-grasp point (`policy`, or what an agent deploys on
    this env), then transit, line up, descend, close, lift and hold (DART's own object position
    decides `lifted`)."""
    env = ReachEnv(faults=faults, with_object=True, terminate_on_success=True)
    policy = policy_on(policy, env)
    env.reset(seed=seed)
    pre = env.target + np.array([0.0, 0.0, PRE_GRASP_HEIGHT])
    obs, info = env.reset(seed=seed, options={"target": pre})  # the object stands under `pre`
    start = env.plant.object_position
    done = False
    while not done:  # the learned reach, to the pre-grasp point
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    grasp = Grasp(env, pre, seed)
    for phase in (grasp.transit, grasp.line_up, grasp.descend, grasp.close, grasp.lift_and_hold):
        obs = phase(obs)
    rise = float(env.plant.object_position[2] - start[2])
    return {
        "reached": bool(info["is_success"]),
        "object_rise_m": rise,
        "lifted": bool(rise >= LIFTED),
        "reach_error_m": info["position_error_m"],
        "final_hand_z_m": float(OBS.hand_position(obs)[2]),
    }
