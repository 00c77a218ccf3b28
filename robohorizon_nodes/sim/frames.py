"""Frames, joints and contacts of PyBullet bodies: the generic helpers tasks use to read their objects.

A generated URDF body's base-link frame is not where PyBullet reports its base (that is the centre of mass),
so every frame here goes through :func:`base_frame`. ``pb`` is a ``BulletClient``; points are metres in world
or body-local coordinates as each name says.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def joint_index(pb, body: int, name: str) -> int:
    for j in range(pb.getNumJoints(body)):
        if pb.getJointInfo(body, j)[1].decode() == name:
            return j
    raise KeyError(f"body {body} has no joint {name!r}")


def apply_joint_friction(pb, body: int, force: float = 1.0) -> None:
    """Replace PyBullet's default (stiff, position-holding) joint motors by a weak velocity motor towards 0,
    which behaves like dry friction: parts stay where they are pushed but move when pushed."""
    for j in range(pb.getNumJoints(body)):
        if pb.getJointInfo(body, j)[2] in (pb.JOINT_PRISMATIC, pb.JOINT_REVOLUTE):
            pb.setJointMotorControl2(body, j, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=force)


def set_joint_friction(pb, body: int, joint: int, force: float) -> None:
    """Friction of one joint (N for prismatic, N m for revolute), as in :func:`apply_joint_friction`."""
    pb.setJointMotorControl2(body, joint, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=force)


def joint_position(pb, body: int, joint: int) -> float:
    return float(pb.getJointState(body, joint)[0])


def base_frame(pb, body: int):
    """(position, quaternion) of the body's URDF base-link frame. PyBullet reports the base's centre of mass
    instead, which for the generated furniture sits well away from the link origin."""
    com_pos, com_orn = pb.getBasePositionAndOrientation(body)
    info = pb.getDynamicsInfo(body, -1)
    inv_pos, inv_orn = pb.invertTransform(info[3], info[4])
    return pb.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)


def to_world(pb, body: int, local_point: Sequence[float]) -> np.ndarray:
    """A point given in a body's base-link frame, in world coordinates."""
    pos, orn = base_frame(pb, body)
    return np.asarray(pb.multiplyTransforms(pos, orn, list(local_point), (0, 0, 0, 1))[0])


def to_local(pb, body: int, world_point: Sequence[float]) -> np.ndarray:
    pos, orn = base_frame(pb, body)
    inv_pos, inv_orn = pb.invertTransform(pos, orn)
    return np.asarray(pb.multiplyTransforms(inv_pos, inv_orn, list(world_point), (0, 0, 0, 1))[0])


def link_frame(pb, body: int, link: int):
    """(position, quaternion) of a link's URDF frame (-1 = the base)."""
    if link < 0:
        return base_frame(pb, body)
    state = pb.getLinkState(body, link, computeForwardKinematics=True)
    return state[4], state[5]


def link_to_local(pb, body: int, link: int, world_point: Sequence[float]) -> np.ndarray:
    """A world point in a link's frame (e.g. an object's centre in a drawer's frame)."""
    pos, orn = link_frame(pb, body, link)
    inv_pos, inv_orn = pb.invertTransform(pos, orn)
    return np.asarray(pb.multiplyTransforms(inv_pos, inv_orn, list(world_point), (0, 0, 0, 1))[0])


def base_pose_xyz_yaw(pb, body: int) -> tuple[np.ndarray, float]:
    """World position of the base-link frame (m) and its yaw about world z (rad), for the task state."""
    pos, orn = base_frame(pb, body)
    return np.asarray(pos, np.float64), float(pb.getEulerFromQuaternion(orn)[2])


def point_in_local_box(local_point: Sequence[float], lo: Sequence[float], hi: Sequence[float]) -> bool:
    return bool(np.all(np.asarray(local_point) >= lo) and np.all(np.asarray(local_point) <= hi))


def fingers_touch_link(pb, robot_body: int, finger_joints: Sequence[int], body: int, link: int) -> bool:
    """Both fingers touch one link of a body (a handle on a drawer, not just anywhere on the cabinet)."""
    return all(bool(pb.getContactPoints(bodyA=robot_body, bodyB=body, linkIndexA=f, linkIndexB=link))
               for f in finger_joints)


def base_position_and_rotation(pb, body: int) -> tuple[np.ndarray, np.ndarray]:
    """A body's base (centre-of-mass) frame: world position (3,) m and rotation matrix (3, 3); column 2 is its
    axis (for a part built along its local z, e.g. a bulb, a leg, a door)."""
    pos, orn = pb.getBasePositionAndOrientation(body)
    return np.asarray(pos, np.float64), np.asarray(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)


def tilt_rad(pb, body: int) -> float:
    """Angle (rad) between a body's local z axis and world up."""
    return float(np.arccos(np.clip(base_position_and_rotation(pb, body)[1][2, 2], -1.0, 1.0)))
