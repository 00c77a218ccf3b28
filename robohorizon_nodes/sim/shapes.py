"""Objects built from PyBullet primitives (boxes, cylinders, spheres), so no mesh files are needed.

A body is a list of :class:`Part` rigidly joined: the first part is the base, the others are links on fixed
joints. Positions in metres in the body frame, orientations as XYZ Euler angles in radians, colours RGBA 0..1.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np


@dataclasses.dataclass(frozen=True)
class Part:
    kind: str                                   # "box" | "cylinder" | "sphere"
    size: tuple[float, ...]                     # box: half extents (x, y, z); cylinder: (radius, length); sphere: (radius,)
    pos_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)
    collide: bool = True

    def volume_m3(self) -> float:
        if self.kind == "box":
            return 8.0 * self.size[0] * self.size[1] * self.size[2]
        if self.kind == "cylinder":
            return np.pi * self.size[0] ** 2 * self.size[1]
        return 4.0 / 3.0 * np.pi * self.size[0] ** 3


def box(half_m: Sequence[float], pos_m=(0.0, 0.0, 0.0), rgba=(0.8, 0.8, 0.8, 1.0), euler_rad=(0.0, 0.0, 0.0)) -> Part:
    return Part("box", tuple(float(v) for v in half_m), tuple(pos_m), tuple(euler_rad), tuple(rgba))


def cylinder(radius_m: float, length_m: float, pos_m=(0.0, 0.0, 0.0), rgba=(0.8, 0.8, 0.8, 1.0),
             euler_rad=(0.0, 0.0, 0.0)) -> Part:
    return Part("cylinder", (float(radius_m), float(length_m)), tuple(pos_m), tuple(euler_rad), tuple(rgba))


def sphere(radius_m: float, pos_m=(0.0, 0.0, 0.0), rgba=(0.8, 0.8, 0.8, 1.0)) -> Part:
    return Part("sphere", (float(radius_m),), tuple(pos_m), (0.0, 0.0, 0.0), tuple(rgba))


def open_box_parts(inner_half_m: float, wall_m: float, wall_half_z_m: float, wall_z_m: float,
                   floor_half_z_m: float, floor_rgba, wall_rgba) -> list[Part]:
    """A square open-top box (a bin, an umbrella stand): the floor, whose centre is the body frame, then the
    walls at +x, -x, +y, -y, their centres ``wall_z_m`` above the floor's centre. (URDF furniture has its own:
    :func:`robohorizon_nodes.sim.articulated.open_box_walls`.)"""
    half_outer = inner_half_m + wall_m
    return [
        box((half_outer, half_outer, floor_half_z_m), rgba=floor_rgba),
        box((wall_m / 2, half_outer, wall_half_z_m), pos_m=(half_outer - wall_m / 2, 0, wall_z_m), rgba=wall_rgba),
        box((wall_m / 2, half_outer, wall_half_z_m), pos_m=(-half_outer + wall_m / 2, 0, wall_z_m), rgba=wall_rgba),
        box((half_outer, wall_m / 2, wall_half_z_m), pos_m=(0, half_outer - wall_m / 2, wall_z_m), rgba=wall_rgba),
        box((half_outer, wall_m / 2, wall_half_z_m), pos_m=(0, -half_outer + wall_m / 2, wall_z_m), rgba=wall_rgba),
    ]


def _shape_args(pb, part: Part) -> dict:
    if part.kind == "box":
        return {"shapeType": pb.GEOM_BOX, "halfExtents": list(part.size)}
    if part.kind == "cylinder":
        return {"shapeType": pb.GEOM_CYLINDER, "radius": part.size[0], "length": part.size[1]}
    if part.kind == "sphere":
        return {"shapeType": pb.GEOM_SPHERE, "radius": part.size[0]}
    raise ValueError(f"unknown part kind {part.kind!r}")


def part_shapes(pb, parts: Sequence[Part]) -> tuple[list[int], list[int]]:
    """(collision shape ids, visual shape ids) of ``parts`` in client ``pb``; -1 where a part does not collide."""
    col, vis = [], []
    for part in parts:
        args = _shape_args(pb, part)
        col_args = dict(args)
        if part.kind == "cylinder":  # PyBullet names the cylinder length "height" for collision shapes only
            col_args["height"] = col_args.pop("length")
        col.append(pb.createCollisionShape(**col_args) if part.collide else -1)
        vis.append(pb.createVisualShape(rgbaColor=list(part.rgba), **args))
    return col, vis


def create_body(pb, parts: Sequence[Part], mass_kg: float, pos_m, yaw_rad: float = 0.0,
                lateral_friction: float = 1.0) -> int:
    """Create one rigid body from ``parts`` in client ``pb`` (a BulletClient); mass 0 makes it static.

    The mass is split over the parts by volume. Returns the body id; the body frame is the base part's frame
    placed at ``pos_m`` with rotation ``yaw_rad`` about world z.
    """
    if not parts:
        raise ValueError("a body needs at least one part")
    volumes = np.array([p.volume_m3() for p in parts])
    masses = mass_kg * volumes / volumes.sum()
    col, vis = part_shapes(pb, parts)
    base = parts[0]
    if any(base.pos_m) or any(base.euler_rad):
        raise ValueError("the first part is the body frame: give it pos_m = euler_rad = 0")
    n = len(parts) - 1
    body = pb.createMultiBody(
        baseMass=float(masses[0]), baseCollisionShapeIndex=col[0], baseVisualShapeIndex=vis[0],
        basePosition=list(pos_m), baseOrientation=pb.getQuaternionFromEuler((0.0, 0.0, yaw_rad)),
        linkMasses=[float(m) for m in masses[1:]],
        linkCollisionShapeIndices=col[1:], linkVisualShapeIndices=vis[1:],
        linkPositions=[list(p.pos_m) for p in parts[1:]],
        linkOrientations=[pb.getQuaternionFromEuler(p.euler_rad) for p in parts[1:]],
        linkInertialFramePositions=[[0.0, 0.0, 0.0]] * n,
        linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkParentIndices=[0] * n, linkJointTypes=[pb.JOINT_FIXED] * n,
        linkJointAxis=[[0.0, 0.0, 1.0]] * n,
    )
    for link in range(-1, n):
        pb.changeDynamics(body, link, lateralFriction=lateral_friction)
    return body


def body_pose(pb, body: int) -> tuple[np.ndarray, float]:
    """World position (3,) in metres and yaw about world z in radians of a body's base frame."""
    pos, orn = pb.getBasePositionAndOrientation(body)
    yaw = pb.getEulerFromQuaternion(orn)[2]
    return np.asarray(pos, dtype=np.float64), float(yaw)
