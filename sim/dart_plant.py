"""The DART plant: the arm driven by joint torques (actuation="torque") or by models of its Dynamixel
servos' position loops (actuation="servo", the real arm), with faults acting on its physics."""

from __future__ import annotations

import math

import dartpy as dart
import numpy as np

from bpm_control.models.arm import Arm
from bpm_control.models.fault_schedule import DEFAULT_DEADBAND, FaultSchedule
from bpm_control.models.faults import Fault, FaultSet
from bpm_control.models.gripper_servo import GripperServo
from bpm_control.models.linalg import clamp, solve
from bpm_control.models.plant import (
    DEFAULT_DT,
    GRIPPER,
    Actuation,
    Command,
    Measurement,
)
from bpm_control.models.rotations import quaternion_xyzw
from bpm_control.models.scene import HOME, OBJECT
from bpm_control.models.servo_models import ARM_SERVOS, ServoBank, servo_loop_constants
from bpm_control.sim.world import (
    exclude_pairs,
    load_arm_skeleton,
    make_object,
    make_table,
)

DEFAULT_SIM_DT = 0.0025  # DART time step (2 per control period)
# servo actuation: 8 per period — the stiff loops of the light AX-12A wrist joints overshoot their
# motors' no-load speed in DART at coarser steps (a step artefact, not the servos)
SERVO_SIM_DT = 0.000625
ARMATURE_ITERATIONS = 6  # DART steps at most per substep, to agree on the rotors' acceleration
CONSTRAINT_FORCE_TOLERANCE = 1e-3  # N·m (N): the force error of a step that agrees
ACTUATIONS = tuple(a.value for a in Actuation)


class DartPlant:
    """The arm, table and object in DART; `step()` advances one control period of `dt` seconds.

    Faults act on the physics: a frozen joint is LOCKED in DART; offset and imprecise joints have a
    hidden angle between link and servo, so the encoder reports link − δ (or link − ε) while the
    physical link, driven by the same torques, sits where the servo believes is δ further on.

    DART enforces the URDF's hard stops and, with `velocity_clamp` (the default), its velocity
    limits too, as constraints: no joint then exceeds its limit whatever the torques. With
    `velocity_clamp=False` a joint moves as fast as the torques (and the servo models) drive it,
    which is what measures the speed a controller keeps by itself.
    """

    def __init__(
        self,
        arm: Arm | None = None,
        dt: float = DEFAULT_DT,
        seed: int = 0,
        sim_dt: float | None = None,
        with_object: bool = True,
        deadband: float = DEFAULT_DEADBAND,
        encoder_resolution: np.ndarray | None = None,
        encoder_noise: float = 0.0,
        actuation: Actuation | str = Actuation.TORQUE,
        servo_models: tuple[str, ...] = ARM_SERVOS,
        velocity_clamp: bool = True,
    ) -> None:
        actuation = Actuation.parse(actuation)
        if sim_dt is None:
            sim_dt = SERVO_SIM_DT if actuation is Actuation.SERVO else DEFAULT_SIM_DT
        _check_settings(dt, sim_dt, encoder_noise, encoder_resolution)
        substeps = dt / sim_dt
        self.arm = arm if arm is not None else Arm.default()
        self.dt = float(dt)
        self.substeps = int(round(substeps))
        self.encoder_resolution = (
            None if encoder_resolution is None else np.asarray(encoder_resolution, float)
        )
        self.encoder_noise = float(encoder_noise)
        self._rng = np.random.default_rng(seed)

        self._build_world(sim_dt, with_object)
        self.velocity_clamp = bool(velocity_clamp)
        if not self.velocity_clamp:  # no joint speed but what the torques and the servos give
            for i in range(self.skeleton.getNumDofs()):
                self.skeleton.getDof(i).setVelocityLowerLimit(-math.inf)
                self.skeleton.getDof(i).setVelocityUpperLimit(math.inf)
        self._ee_body = self.skeleton.getBodyNode(self.arm.ee_frame)
        self._arm_bodies = {
            self.skeleton.getBodyNode(i).getName() for i in range(self.skeleton.getNumBodyNodes())
        }
        self._effort = self.arm.effort_limit
        self.actuation = actuation
        self.servos = ServoBank(servo_models) if actuation is Actuation.SERVO else None
        self._gripper = GripperServo(self.arm.velocity_limit[GRIPPER], max_force=float(self._effort[GRIPPER]))
        # the joints' dampers (the URDF's, plus the motors' back-EMF and D gain on a servo plant) and
        # the servo loops' springs are applied by `_step_with_armature`, taken implicitly there; DART's
        # own are off: its constraint impulses see the bare links' mass matrix, so a hard stop's
        # impulse against a joint damper of DART's leaks (h·D + h²·K)·M⁻¹·f into the light neighbours
        urdf_damping = np.array([self.skeleton.getDof(i).getDampingCoefficient() for i in range(self.arm.nq)])
        back_emf = np.zeros(self.arm.nq)
        if self.servos is not None:  # the motors' back-EMF (+ D gain): a constant damper
            back_emf[: len(servo_models)] = servo_loop_constants(servo_models)[1]
        self._damping = urdf_damping + back_emf
        for i in range(self.arm.nq):
            self.skeleton.getDof(i).setDampingCoefficient(0.0)
            self.skeleton.getDof(i).setSpringStiffness(0.0)
        self._spring = np.zeros(self.arm.nq)  # the servo loops' joint springs (stiffness, rest on the link)
        self._spring_rest = np.zeros(self.arm.nq)
        self._armature = self.arm.armature
        self._schedule = FaultSchedule(self.arm.lower, self.arm.upper, self._rng, deadband)
        self.reset()

    def _build_world(self, sim_dt: float, with_object: bool) -> None:
        """DART's world: the arm, the table and (optionally) the object, the checked pairs only."""
        self.world = dart.simulation.World()
        self.world.setTimeStep(sim_dt)
        self._sim_dt = self.world.getTimeStep()  # read once: a dartpy call costs more than the arithmetic
        self.world.setGravity(np.array([0.0, 0.0, -9.81]))
        self.skeleton = load_arm_skeleton(self.arm)
        self.table = make_table()
        self.object = make_object() if with_object else None
        for skel in (self.skeleton, self.table, self.object):
            if skel is not None:
                self.world.addSkeleton(skel)
        exclude_pairs(self.world, self.skeleton, self.arm)

    # --- Plant protocol ----------------------------------------------------------------------
    def reset(self, q0: np.ndarray | None = None) -> Measurement:
        """Healthy arm at rest at q0 (HOME by default), time 0, object back on the table."""
        q = HOME.copy() if q0 is None else self.arm.check_q(q0, "q0")
        lo, hi = self.arm.lower, self.arm.upper
        if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
            bad = int(np.argmax((q < lo - 1e-9) | (q > hi + 1e-9)))
            raise ValueError(
                f"q0[{bad}]={q[bad]:.4f} is outside the joint limits [{lo[bad]:.4f}, {hi[bad]:.4f}]"
            )
        self.world.reset()
        self._constraint_force = np.zeros(self.arm.nq)
        self._clear_faults()
        self.skeleton.setPositions(q)
        self.skeleton.setVelocities(np.zeros(self.arm.nq))
        if self.object is not None:
            self.object.setPositions(np.r_[np.zeros(3), np.array(OBJECT.center)])
            self.object.setVelocities(np.zeros(6))
        self._command = Command(q_des=q, tau=self.skeleton.getGravityForces())  # hold until told otherwise
        if self.servos is not None:
            self.servos.reset(q[: len(self.servos.models)])
        self._gripper.reset()
        return self._measure(0, 0, 0)

    def reseed(self, seed: int) -> None:
        """Restart the plant's random stream (imprecision draws, encoder noise)."""
        self._rng = np.random.default_rng(seed)
        self._schedule.rng = self._rng

    def place_object(self, xy: np.ndarray) -> None:
        """Stand the object on the table at (x, y), at rest."""
        if self.object is None:
            raise ValueError("this plant was built with_object=False")
        self.object.setPositions(np.r_[np.zeros(3), float(xy[0]), float(xy[1]), OBJECT.center[2]])
        self.object.setVelocities(np.zeros(6))

    @property
    def object_position(self) -> np.ndarray:
        if self.object is None:
            raise ValueError("this plant was built with_object=False")
        return self.object.getPositions()[3:].copy()

    @property
    def object_rotation(self) -> np.ndarray:
        """The object's orientation (3 × 3, world)."""
        if self.object is None:
            raise ValueError("this plant was built with_object=False")
        return self.object.getBodyNode(0).getWorldTransform().rotation().copy()

    def apply(self, command: Command) -> None:
        if not isinstance(command, Command):
            raise ValueError(f"apply() takes a Command, got {type(command).__name__}")
        self._command = command

    def step(self) -> Measurement:
        counts = np.zeros(3, dtype=int)
        for _ in range(self.substeps):
            if self._schedule.busy:
                self._update_faults()
            # actuators saturate at their stall torque; a LOCKED joint ignores commands
            tau = clamp(self._command.tau, -self._effort, self._effort)
            if self.servos is not None:
                links = self.skeleton.getPositions()
                tau[: len(self.servos.models)] = self._drive_servos(links)
                tau[GRIPPER] = self._gripper.force(
                    float(links[GRIPPER]),
                    float(self.skeleton.getVelocities()[GRIPPER]),
                    self._command.q_des[GRIPPER],
                    self._sim_dt,
                )
            tau[self._schedule.frozen] = 0.0
            self._step_with_armature(tau)
            if self.world.getLastCollisionResult().getNumContacts():
                counts += self._count_contacts()
        return self._measure(*counts)

    def inject(self, faults: FaultSet) -> None:
        """Add faults; each takes effect `onset` seconds of simulated time from now (0: at once)."""
        self._schedule.inject(faults, self.world.getTime())
        self._update_faults()

    def close(self) -> None:
        pass

    # --- state --------------------------------------------------------------------------------
    @property
    def faults(self) -> FaultSet:
        return self._schedule.faults

    @property
    def link_positions(self) -> np.ndarray:
        """The true joint angles in DART (what the encoders would read on a healthy arm)."""
        return self.skeleton.getPositions().copy()

    @property
    def frozen_mask(self) -> np.ndarray:
        """Which joints are locked now (active frozen faults)."""
        return self._schedule.frozen.copy()

    @property
    def hidden_offset(self) -> np.ndarray:
        """Link angle minus encoder angle per joint (δ or ε of active faults, else 0)."""
        return self._schedule.hidden.copy()

    # --- internals ----------------------------------------------------------------------------
    def _clear_faults(self) -> None:
        for i in range(self.arm.nq):
            self.skeleton.getJoint(self.arm.joint_names[i]).setActuatorType(dart.dynamics.ActuatorType.FORCE)
        self._schedule.clear()

    def _update_faults(self) -> None:
        now, links = self.world.getTime(), self.skeleton.getPositions()
        for fault in self._schedule.advance(now, links, self._command.landing_goal):
            if fault.mode == "frozen":
                self._lock(fault)

    def _lock(self, fault: Fault) -> None:
        i = fault.index
        q, v = self.skeleton.getPositions(), self.skeleton.getVelocities()
        q[i], v[i] = self._schedule.frozen_at[i], 0.0
        self.skeleton.setPositions(q)
        self.skeleton.setVelocities(v)
        self.skeleton.getJoint(self.arm.joint_names[i]).setActuatorType(dart.dynamics.ActuatorType.LOCKED)

    def _step_with_armature(self, tau: np.ndarray) -> None:
        """One DART step of the arm with its rotors, its joint dampers and its servo springs.

        dartpy has no joint armature, and DART's constraint impulses (hard stops, the velocity
        clamp, contacts) move the bare links as if no damper or spring resisted them, so the plant
        takes the rotors, dampers D and springs K itself: DART's bare links are given
        τ − I_a·g − D·(q̇ + h·g) − K·(q + h·q̇ + h²·g − rest), g the joints' acceleration over the step
        (the dampers and springs at the step's end, as an implicit step takes them). The step is
        right when the links' own acceleration q̈ (read back from the velocity change) equals g.
        Free of constraints, g = A⁻¹ (τ + f_c − D·q̇ − K·(q + h·q̇ − rest) − C),
        A = M + I_a + h·D + h²·K (M and C from DART), f_c the generalized force of DART's
        constraints as last found. A constraint changes how q̈ follows g (a blocked jaw does not move
        whatever it is given), so a step whose q̈ misses g is taken again from the same state, up to
        `ARMATURE_ITERATIONS` times, by Broyden's method from the free Jacobian (its first retry is
        the plain f_c update; the secant learns the constrained directions, where that update alone
        would creep: by 1 − I_a/(m + I_a), 3 % a try for the jaw and its rotor). The step kept is
        the one whose force error I_a·(q̈ − g) and M·(q̈ − g) is least. Locked joints do not
        accelerate."""
        h, K, D = self._sim_dt, self._spring, self._damping
        q, v = self.skeleton.getPositions(), self.skeleton.getVelocities()
        coriolis_gravity = self.skeleton.getCoriolisAndGravityForces()
        at_start = -D * v - K * (q + h * v - self._spring_rest)  # the dampers and springs at g = 0
        passive = at_start - coriolis_gravity
        bare = self.skeleton.getMassMatrix()
        # what the rotors, dampers and springs take per unit of the step's acceleration
        resisting = self._armature + h * D + h * h * K
        frozen = self._schedule.frozen
        free: slice | np.ndarray = slice(None)  # the joints that move: all but the locked ones
        M, resisting_free = bare, resisting
        if frozen.any():
            free = np.flatnonzero(~frozen)
            M, resisting_free = bare[np.ix_(free, free)], resisting[free]
        A = M.copy()
        A.flat[:: len(resisting_free) + 1] += resisting_free
        armature = self._armature[free]
        start = self._snapshot(q, v)
        guess = solve(A, (tau + self._constraint_force + passive)[free])
        jacobian: np.ndarray | None = None  # of the miss q̈ − g in g: −M⁻¹A while nothing binds
        best: tuple[float, np.ndarray] | None = None
        previous: tuple[np.ndarray, np.ndarray] | None = None
        for attempt in range(ARMATURE_ITERATIONS):
            if attempt:
                self._restore(start)
            applied = self._apply_rotors(tau + at_start, resisting, free, guess)
            miss = ((self.skeleton.getVelocities() - v) / h)[free] - guess
            error = max(np.maximum.reduce(np.abs(armature * miss)), np.maximum.reduce(np.abs(M @ miss)))
            if best is None or error < best[0]:
                best = (error, guess)
            if error <= CONSTRAINT_FORCE_TOLERANCE:
                break
            next_guess = None
            if attempt < ARMATURE_ITERATIONS - 1:
                jacobian, next_guess = self._broyden(jacobian, previous, guess, miss, M, A)
            if next_guess is None:
                if best[1] is not guess:  # out of tries: end on the best of them
                    self._restore(start)
                    applied = self._apply_rotors(tau + at_start, resisting, free, best[1])
                break
            previous, guess = (guess, miss), next_guess
        found = bare @ ((self.skeleton.getVelocities() - v) / h) - (applied - coriolis_gravity)
        found[frozen] = 0.0
        self._constraint_force = found

    @staticmethod
    def _broyden(
        jacobian: np.ndarray | None,
        previous: tuple[np.ndarray, np.ndarray] | None,
        guess: np.ndarray,
        miss: np.ndarray,
        M: np.ndarray,
        A: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Broyden's good method on the miss q̈ − g: its Jacobian in g (the free one, −M⁻¹A, first;
        then updated by the last secant) and the next guess at the rotors' acceleration, None where
        the secant has nothing to learn from or the Jacobian is singular."""
        if previous is None or jacobian is None:
            jacobian = -solve(M, A)
        else:
            step, change = guess - previous[0], miss - previous[1]
            length = float(step @ step)
            if length == 0.0:
                return jacobian, None
            jacobian += np.outer(change - jacobian @ step, step) / length
        try:
            return jacobian, guess - np.linalg.solve(jacobian, miss)
        except np.linalg.LinAlgError:
            return jacobian, None

    def _apply_rotors(
        self, force: np.ndarray, resisting: np.ndarray, free: slice | np.ndarray, acceleration: np.ndarray
    ) -> np.ndarray:
        """One DART step with the links given `force` (the drive, dampers and springs at rest) less
        what the rotors, dampers and springs take (`resisting` per unit) at this acceleration of the
        free joints; the forces applied."""
        applied = force.copy()
        applied[free] -= resisting[free] * acceleration
        self.skeleton.setForces(applied)
        self.world.step()
        return applied

    def _snapshot(self, q: np.ndarray, v: np.ndarray) -> tuple:
        """The world's state before a step (the arm's q, v as read), to take the step again."""
        states = [(self.skeleton, q, v)]
        if self.object is not None:
            states.append((self.object, self.object.getPositions(), self.object.getVelocities()))
        return self.world.getTime(), states

    def _restore(self, snapshot: tuple) -> None:
        t, states = snapshot
        self.world.setTime(t)
        for skeleton, q, v in states:
            skeleton.setPositions(q)
            skeleton.setVelocities(v)

    def _drive_servos(self, links: np.ndarray) -> np.ndarray:
        """Each servo closes its loop on its own encoder (link − hidden angle), toward q_des at the
        moving speed |dq_des|: its spring is the joint's spring, taken implicitly with the joint's
        damper (its back-EMF, set at construction) by `_step_with_armature` (the stiff loop of a
        light wrist joint would blow up an explicit step); the bounded rest returns as torque. The
        gripper's own servo (`GripperServo`, explicit: the jaw's loop is soft) follows q_des at the
        jaw's speed."""
        n = len(self.servos.models)
        hidden = self._schedule.hidden[:n]
        encoder = links[:n] - hidden
        c = self._command
        drive = self.servos.drive(np.asarray(c.q_des)[:n], np.asarray(c.dq_des)[:n], encoder, self._sim_dt)
        self._spring[:n] = drive.stiffness
        self._spring_rest[:n] = drive.rest + hidden  # the spring acts on the link angle
        return drive.torque

    def _count_contacts(self) -> np.ndarray:
        counts = np.zeros(3, dtype=int)
        result = self.world.getLastCollisionResult()
        n = result.getNumContacts()
        for k in range(n):
            contact = result.getContact(k)
            a = contact.collisionObject1.getShapeFrame().getName().rsplit("_ShapeNode_", 1)[0]
            b = contact.collisionObject2.getShapeFrame().getName().rsplit("_ShapeNode_", 1)[0]
            arm_a, arm_b = a in self._arm_bodies, b in self._arm_bodies
            if arm_a and arm_b:
                counts[0] += 1
            elif arm_a or arm_b:
                other = b if arm_a else a
                counts[1 if other == "table" else 2] += 1
        return counts

    def _measure(self, self_contacts: int, table_contacts: int, object_contacts: int) -> Measurement:
        q = self.skeleton.getPositions() - self._schedule.hidden
        dq = self.skeleton.getVelocities().copy()
        if self.encoder_noise > 0:
            q = q + self._rng.normal(0.0, self.encoder_noise, q.shape)
        if self.encoder_resolution is not None:
            q = np.round(q / self.encoder_resolution) * self.encoder_resolution
        T = self._ee_body.getWorldTransform().matrix()
        quat = quaternion_xyzw(T[:3, :3])
        return Measurement(
            t=self.world.getTime(),
            q=q,
            dq=dq,
            ee_pose=(T[:3, 3].copy(), quat),
            self_contacts=int(self_contacts),
            table_contacts=int(table_contacts),
            object_contacts=int(object_contacts),
            actuation=self.actuation,
        )


def _check_settings(
    dt: float, sim_dt: float, encoder_noise: float, encoder_resolution: np.ndarray | None
) -> None:
    """One clear error for a plant setting that cannot work."""
    substeps = dt / sim_dt if sim_dt else math.inf
    if not (dt > 0 and sim_dt > 0) or abs(substeps - round(substeps)) > 1e-9:
        raise ValueError(f"dt={dt} must be a positive multiple of sim_dt={sim_dt}")
    if not (isinstance(encoder_noise, (int, float)) and math.isfinite(encoder_noise) and encoder_noise >= 0):
        raise ValueError(f"encoder_noise must be a finite std ≥ 0 rad, got {encoder_noise!r}")
    if encoder_resolution is not None:
        resolution = np.asarray(encoder_resolution, float)
        if not (np.isfinite(resolution).all() and (resolution > 0).all()):
            raise ValueError(f"encoder_resolution must be finite and > 0, got {encoder_resolution!r}")
