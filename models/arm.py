"""The arm on Pinocchio: kinematics, dynamics and coal distances, from the shipped URDF.

The URDF's cylinders are the physical link shapes (DART collides those). The collision model here
replaces each cylinder by the capsule that encloses it (same radius, hemispherical caps on both ends),
so a distance margin kept on these capsules is a margin on the physical shapes too, and distance
gradients stay smooth where a cylinder's flat end would have had a kink.
"""

from __future__ import annotations

import operator
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Literal

import coal
import numpy as np
import pinocchio as pin

from bpm_control.models.plant import GRIPPER
from bpm_control.models.rotations import quaternion_xyzw
from bpm_control.models.scene import TABLE
from bpm_control.models.servo_models import ARM_SERVOS, joint_armature

EE_FRAME = "ee_link"
TABLE_GEOMETRY = "table"


@dataclass(frozen=True)
class CollisionPair:
    """One checked pair: geometry names, the URDF links that carry them, and the kind of pair."""

    geometry_a: str
    geometry_b: str
    link_a: str
    link_b: str
    kind: Literal["self", "table"]


@dataclass
class DistanceRows:
    """Pairs closer than a detection distance: their distances and d(distance)/dq rows (k × nv)."""

    distance: np.ndarray
    jacobian: np.ndarray
    pair_index: np.ndarray


_DistanceResult = type(coal.DistanceResult())
_MIN_DISTANCE = operator.attrgetter("min_distance")
_NORMAL = operator.attrgetter("normal")
_POINT_1 = _DistanceResult.getNearestPoint1


class Arm:
    """The 8-DOF arm (joint1..joint7, gripper_joint) with its scene's table as a collision object.

    Each joint carries its servo's reflected rotor inertia as Pinocchio's `model.armature` (from
    `servo_models`, joints 1..7 in order; the jaw its gripper servo's, through the linkage), which
    CRBA, RNEA and ABA include."""

    def __init__(
        self, urdf_path: str | Path, ee_frame: str = EE_FRAME, servo_models: tuple[str, ...] = ARM_SERVOS
    ) -> None:
        path = Path(urdf_path)
        if not path.is_file():
            raise ValueError(f"URDF file not found: {str(path)!r}")
        try:
            ET.parse(path)
            self.model = pin.buildModelFromUrdf(str(path))
            self.geometry = pin.buildGeomFromUrdf(self.model, str(path), pin.GeometryType.COLLISION)
        except (ET.ParseError, RuntimeError, ValueError) as exc:
            raise ValueError(f"malformed URDF {str(path)!r}: {exc}") from exc
        if self.model.nq != 8 or not self.model.existFrame(ee_frame):
            raise ValueError(
                f"URDF {str(path)!r} is not the 8-DOF arm with frame {ee_frame!r} (nq={self.model.nq})"
            )
        self.model.armature = joint_armature(
            servo_models, self.model.nv, jaw_force_limit=float(self.model.effortLimit[GRIPPER])
        )
        self.urdf_path = path.resolve()
        self.ee_frame = ee_frame
        self.data = self.model.createData()
        self._ee_id = self.model.getFrameId(ee_frame)
        self._capsules_for_cylinders()
        self._add_table()
        self.collision_pairs = self._add_collision_pairs()
        self.geometry_data = pin.GeometryData(self.geometry)
        for request in self.geometry_data.distanceRequests:
            request.gjk_tolerance = 1e-9  # the default 1e-6 leaves ~1e-6 of noise on distances
        self._support_mask = self._joint_support_masks()
        self._results = list(self.geometry_data.distanceResults)  # references, updated in place
        objs = self.geometry.geometryObjects
        pair_joints = np.array(
            [[objs[p.first].parentJoint, objs[p.second].parentJoint] for p in self.geometry.collisionPairs],
            dtype=int,
        )
        # per pair, the columns its witness points see: +1 for the joints that move only its second
        # body, −1 for those that move only its first
        self._pair_columns = self._support_mask[pair_joints[:, 1]] - self._support_mask[pair_joints[:, 0]]

    @classmethod
    def default(cls) -> Arm:
        """The shipped arm (package data models/arm.urdf)."""
        return cls(Path(str(resources.files("bpm_control.models") / "arm.urdf")))

    # --- description -------------------------------------------------------------------------
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names[1:])

    @property
    def lower(self) -> np.ndarray:
        return self.model.lowerPositionLimit.copy()

    @property
    def upper(self) -> np.ndarray:
        return self.model.upperPositionLimit.copy()

    @property
    def velocity_limit(self) -> np.ndarray:
        return self.model.velocityLimit.copy()

    @property
    def effort_limit(self) -> np.ndarray:
        return self.model.effortLimit.copy()

    @property
    def armature(self) -> np.ndarray:
        """kg·m² per joint: the servos' reflected rotor inertia (Pinocchio's model.armature)."""
        return self.model.armature.copy()

    @property
    def excluded_link_pairs(self) -> set[frozenset[str]]:
        """Link pairs never checked: welded together (same joint) or adjacent in the joint tree."""
        links = {
            self._link_of(o): o.parentJoint for o in self.geometry.geometryObjects if o.name != TABLE_GEOMETRY
        }
        out: set[frozenset[str]] = set()
        names = list(links)
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                if not self._pair_checked(links[a], links[b]):
                    out.add(frozenset((a, b)))
        return out

    # --- kinematics and dynamics -----------------------------------------------------------------
    def check_q(self, q: np.ndarray, name: str = "q") -> np.ndarray:
        """q as a float array of shape (nq,), or ValueError naming the bad value."""
        arr = np.asarray(q, dtype=float)
        if arr.shape != (self.nq,):
            raise ValueError(f"{name} must have shape ({self.nq},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf: {arr.tolist()}")
        return arr

    def frame_placement(self, q: np.ndarray, frame: str | None = None) -> pin.SE3:
        q = self.check_q(q)
        fid = self._ee_id if frame is None else self.model.getFrameId(frame)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, fid).copy()

    def ee_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position (3,) and orientation quaternion (x, y, z, w) in the world frame."""
        oMf = self.frame_placement(q)
        return oMf.translation.copy(), quaternion_xyzw(oMf.rotation)

    def frame_jacobian(self, q: np.ndarray, frame: str | None = None) -> np.ndarray:
        """6 × nv Jacobian (linear; angular) of a frame in LOCAL_WORLD_ALIGNED (the end effector by
        default)."""
        q = self.check_q(q)
        fid = self._ee_id if frame is None else self.model.getFrameId(frame)
        return pin.computeFrameJacobian(self.model, self.data, q, fid, pin.LOCAL_WORLD_ALIGNED).copy()

    def hand_step(
        self,
        q: np.ndarray,
        dp: np.ndarray,
        locked: Iterable[int] = (),
        damping: float = 1e-4,
        align: tuple[int, np.ndarray] | None = None,
        preferred: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint change moving the hand by dp (damped least squares on the position Jacobian); the
        gripper and the `locked` joints (numbered 1..7) do not move. With `align=(k, d)` the same
        step also turns the hand's axis k (0: x, 1: y, 2: z) onto the world direction d, leaving the
        rotation about d free; `preferred` (a joint change, nq) is taken as far as the task's null
        space allows."""
        movable = np.ones(self.nq, dtype=bool)
        movable[self.nq - 1] = False
        for j in locked:
            movable[j - 1] = False
        q = np.clip(q, self.lower, self.upper)
        J6 = self.frame_jacobian(q)[:, movable]
        J, task = J6[:3], np.asarray(dp, float)
        if align is not None:
            axis, direction = align[0], np.asarray(align[1], float) / np.linalg.norm(align[1])
            turn = np.cross(self.frame_placement(q).rotation[:, axis], direction)  # ⟂ direction
            free = np.eye(3) - np.outer(direction, direction)  # the spin about `direction` is not asked
            J, task = np.vstack([J, free @ J6[3:]]), np.r_[task, turn]
        pinv = J.T @ np.linalg.inv(J @ J.T + damping * np.eye(len(task)))
        dq = np.zeros(self.nq)
        dq[movable] = pinv @ task
        if preferred is not None:
            extra = np.asarray(preferred, float)[movable]
            dq[movable] += extra - pinv @ (J @ extra)
        return dq

    def turn_step(self, q: np.ndarray, axis: int, direction: np.ndarray, gain: float = 0.5) -> np.ndarray:
        """A joint change turning the hand's axis k toward a world direction (a preference)."""
        J = self.frame_jacobian(q)[3:, : self.nq - 1]
        turn = np.cross(self.frame_placement(q).rotation[:, axis], np.asarray(direction, float))
        dq = np.zeros(self.nq)
        dq[: self.nq - 1] = gain * J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(3), turn)
        return dq

    def clearance_step(self, q: np.ndarray, wanted: float, gain: float = 0.5) -> np.ndarray:
        """A joint change opening every self / table distance below `wanted` (m) toward it (a
        gradient step on Σ (wanted − d)₊² / 2), e.g. as `hand_step`'s null-space preference."""
        rows = self.distance_rows(q, wanted)
        if not len(rows.distance):
            return np.zeros(self.nq)
        return gain * rows.jacobian.T @ (wanted - rows.distance)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) by CRBA, symmetrised."""
        M = pin.crba(self.model, self.data, self.check_q(q))
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """h(q, dq) = C(q, dq) dq + g(q) (RNEA with zero acceleration)."""
        return pin.nonLinearEffects(self.model, self.data, self.check_q(q), self.check_q(dq, "dq")).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self.model, self.data, self.check_q(q)).copy()

    # --- collision distances ---------------------------------------------------------------------
    def collision_distances(self, q: np.ndarray) -> np.ndarray:
        """Signed distances (m) of every pair in `collision_pairs` (negative = penetration)."""
        pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data, self.check_q(q))
        return np.fromiter(map(_MIN_DISTANCE, self._results), float, len(self._results))

    def distance_rows(self, q: np.ndarray, detection_distance: float) -> DistanceRows:
        """Distances below `detection_distance` and their gradients: d_dot = row · dq.

        The row is nᵀ(J_p2 − J_p1) with n the unit normal from the first witness point to the second
        and J_pi the linear Jacobian of the witness point fixed on its body; nᵀ(ω × p) = (p × n)ᵀω.
        A point slid along n keeps its velocity's n component, so both points' weights are p1's.
        """
        q = self.check_q(q)
        pin.computeDistances(self.model, self.data, self.geometry, self.geometry_data, q)
        dist = np.fromiter(map(_MIN_DISTANCE, self._results), float, len(self._results))
        near = (dist < detection_distance).nonzero()[0]
        k = len(near)
        if not k:
            return DistanceRows(distance=dist[near], jacobian=np.zeros((0, self.model.nv)), pair_index=near)
        pin.computeJointJacobians(self.model, self.data, q)
        J = self.data.J  # WORLD frame: linear part = velocity of the body point at the world origin
        # the near pairs' first witness points and normals: each Eigen vector is one Python call, so
        # they are fetched by mapped unbound getters into one array, its columns repeated (x y z x y z)
        # so that the cross product's cyclic shifts are slices
        results = [self._results[i] for i in near.tolist()]
        witness = np.concatenate([*map(_POINT_1, results), *map(_NORMAL, results)]).reshape(2 * k, 3)
        cyclic = np.concatenate((witness, witness), axis=1)
        p1, n = cyclic[:k], cyclic[k:]
        # weights on (v_O; ω) of a witness body: (n, p × n). The second witness point is p1 + d·n
        # (coal's convention, to 1e-16), and (p1 + d·n) × n = p1 × n: both bodies' weights are the
        # same, and the first body's enter negatively
        w = np.empty((k, 6))
        w[:, :3] = witness[k:]
        w[:, 3:] = p1[:, 1:4] * n[:, 2:5] - p1[:, 2:5] * n[:, 1:4]
        rows = (w @ J) * self._pair_columns[near]
        return DistanceRows(distance=dist[near], jacobian=rows, pair_index=near)

    # --- construction helpers --------------------------------------------------------------------
    def _joint_support_masks(self) -> np.ndarray:
        masks = [np.zeros(self.model.nv)]
        for j in range(1, self.model.njoints):
            m = np.zeros(self.model.nv)
            k = j
            while k > 0:
                m[self.model.joints[k].idx_v] = 1.0
                k = self.model.parents[k]
            masks.append(m)
        return np.array(masks)

    def _link_of(self, obj: pin.GeometryObject) -> str:
        if obj.name == TABLE_GEOMETRY:
            return TABLE_GEOMETRY
        return self.model.frames[obj.parentFrame].name

    def _capsules_for_cylinders(self) -> None:
        for obj in self.geometry.geometryObjects:
            if isinstance(obj.geometry, coal.Cylinder):
                cyl = obj.geometry
                obj.geometry = coal.Capsule(cyl.radius, 2 * cyl.halfLength)

    def _add_table(self) -> None:
        table = pin.GeometryObject(
            TABLE_GEOMETRY, 0, pin.SE3(np.eye(3), np.array(TABLE.center)), coal.Box(*TABLE.size)
        )
        self.geometry.addGeometryObject(table)

    def _pair_checked(self, joint_a: int, joint_b: int) -> bool:
        if joint_a == joint_b:
            return False
        return self.model.parents[joint_a] != joint_b and self.model.parents[joint_b] != joint_a

    def _add_collision_pairs(self) -> list[CollisionPair]:
        objs = self.geometry.geometryObjects
        pairs: list[CollisionPair] = []
        for a in range(len(objs)):
            for b in range(a + 1, len(objs)):
                oa, ob = objs[a], objs[b]
                is_table = TABLE_GEOMETRY in (oa.name, ob.name)
                if is_table:
                    if oa.parentJoint == 0 and ob.parentJoint == 0:
                        continue  # static against static
                elif not self._pair_checked(oa.parentJoint, ob.parentJoint):
                    continue
                self.geometry.addCollisionPair(pin.CollisionPair(a, b))
                pairs.append(
                    CollisionPair(
                        oa.name,
                        ob.name,
                        self._link_of(oa),
                        self._link_of(ob),
                        "table" if is_table else "self",
                    )
                )
        return pairs
