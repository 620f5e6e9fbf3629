"""The DART world: the arm skeleton from the URDF, the table, and the graspable object."""

from __future__ import annotations

import dartpy as dart
import numpy as np

from bpm_control.models.arm import Arm
from bpm_control.models.scene import OBJECT, OBJECT_MASS, TABLE

FRICTION = 1.0


def load_arm_skeleton(arm: Arm) -> dart.dynamics.Skeleton:
    """The arm's URDF in DART with a fixed root and no phantom masses."""
    loader = dart.utils.DartLoader()
    options = dart.utils.DartLoaderOptions()
    options.mDefaultRootJointType = dart.utils.DartLoaderRootJointType.FIXED
    inertia = dart.dynamics.Inertia()
    inertia.setMass(1e-9)
    inertia.setMoment(1e-12 * np.eye(3))
    options.mDefaultInertia = inertia  # links without <inertial> would weigh 1 kg otherwise
    loader.setOptions(options)
    skeleton = loader.parseSkeleton(str(arm.urdf_path))
    if skeleton is None or skeleton.getNumDofs() != arm.nq:
        raise ValueError(f"DART could not load the 8-DOF arm from {str(arm.urdf_path)!r}")
    names = [skeleton.getDof(i).getName() for i in range(skeleton.getNumDofs())]
    if names != arm.joint_names:
        raise ValueError(f"DART DOF order {names} differs from Pinocchio's {arm.joint_names}")
    for i in range(skeleton.getNumJoints()):
        joint = skeleton.getJoint(i)
        if joint.getNumDofs():
            joint.setActuatorType(dart.dynamics.ActuatorType.FORCE)
            joint.setLimitEnforcement(True)  # the URDF limits are the hard stops
    _set_friction(skeleton)
    return skeleton


def _box_skeleton(
    name: str,
    size: tuple[float, float, float],
    center: tuple[float, float, float],
    free: bool,
    mass: float = 1.0,
) -> dart.dynamics.Skeleton:
    skeleton = dart.dynamics.Skeleton(name)
    if free:
        joint, body = skeleton.createFreeJointAndBodyNodePair()
    else:
        joint, body = skeleton.createWeldJointAndBodyNodePair()
    body.setName(name)
    shape = dart.dynamics.BoxShape(np.array(size))
    node = body.createShapeNode(shape)
    node.createVisualAspect()
    node.createCollisionAspect()
    node.createDynamicsAspect()
    if free:
        inertia = dart.dynamics.Inertia()
        inertia.setMass(mass)
        inertia.setMoment(shape.computeInertia(mass))
        body.setInertia(inertia)
        skeleton.setPositions(np.r_[np.zeros(3), np.array(center)])
    else:
        T = dart.math.Isometry3()
        T.set_translation(np.array(center))
        joint.setTransformFromParentBodyNode(T)
    _set_friction(skeleton)
    return skeleton


def make_table() -> dart.dynamics.Skeleton:
    return _box_skeleton("table", TABLE.size, TABLE.center, free=False)


def make_object(center: np.ndarray | None = None) -> dart.dynamics.Skeleton:
    c = OBJECT.center if center is None else tuple(center)
    return _box_skeleton("object", OBJECT.size, c, free=True, mass=OBJECT_MASS)


def _set_friction(skeleton: dart.dynamics.Skeleton) -> None:
    for i in range(skeleton.getNumBodyNodes()):
        body = skeleton.getBodyNode(i)
        for k in range(body.getNumShapeNodes()):
            node = body.getShapeNode(k)
            if node.hasDynamicsAspect():
                node.getDynamicsAspect().setFrictionCoeff(FRICTION)


def exclude_pairs(world: dart.simulation.World, skeleton: dart.dynamics.Skeleton, arm: Arm) -> None:
    """Self-collision on, except the link pairs the Pinocchio collision model also excludes."""
    skeleton.enableSelfCollisionCheck()
    skeleton.disableAdjacentBodyCheck()
    collision_filter = world.getConstraintSolver().getCollisionOption().collisionFilter
    for pair in arm.excluded_link_pairs:
        a, b = sorted(pair)
        collision_filter.addBodyNodePairToBlackList(skeleton.getBodyNode(a), skeleton.getBodyNode(b))
